"""Benchmark: two judges of the same grasps, drake_grasp's own Drake test and the DexGraspBench
protocol in MuJoCo (issue 12).

    python benchmarks/judges.py [--quick] [--objects 013 061] [--hands PATH ...] [-k 3]
                                [--fingers 4] [--out benchmarks/results/judges] [--resume]

For every hand (default: Drake's Allegro and the published hands MuJoCo loads: LEAP URDF,
Panda URDF, Shadow MJCF, Robotiq MJCF) and every YCB object (``../shared/objects/ycb``, loaded
with its measured mass from ``benchmarks/ycb_masses.json`` as ``benchmarks/verify.py`` and
``benchmarks/hands.py`` load them), the planner returns up to K grasps with n = 4 fingers (or the
hand's count when it has fewer), and every returned grasp is judged

* by drake_grasp's test (:func:`drake_grasp.simulate.verify_result`, its defaults: the object's
  own mass, k = 1, gravity on, 2 cm / 15 degrees from the settled pose), and by the same test
  with the closing (``VerificationParameters(hold_closing=True)``: the fingers close from the
  plan's pre-grasp while an ideal support carries the object's weight, the closing's motion
  counted from the planned pose);
* by the DexGraspBench protocol (:mod:`drake_grasp.mujoco`) with the benchmark's main settings
  and with the BODex paper's (:meth:`MujocoParameters.bodex_paper`), each with the planner's IK
  pregrasp and squeeze (``planned``) and with the benchmark's converter recipe 0.9 q / 1.1 q
  (``scaled``). The settings are the benchmark's: nothing here is tuned.

Printed and written (``OUT.json`` after every plan, atomically; ``OUT.md`` at the end): per hand
and overall, the pass rate under each judge, the agreement table of drake_grasp's test against
each MuJoCo setting (both pass / only Drake / only MuJoCo / neither, and the fraction of grasps
they agree on), and the object's motion during the closing in MuJoCo (main settings: its
displacement and rotation from the initial pose once the squeeze is reached, before any
disturbance), with how many MuJoCo failures the closing alone already put past a threshold.
``--quick``: six objects (003 005 006 013 055 061; the issue's external check used six).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from hands import hand_label, load_hands, write_json_atomically, ycb_paths
from verify import ROOT, SHARED, YCB, YCB_MASSES

import drake_grasp as dg
from drake_grasp import simulate
from drake_grasp.mujoco import MujocoParameters, verify_mujoco

FORMAT = "drake_grasp.JudgesBenchmark/1"
QUICK = ("003", "005", "006", "013", "055", "061")
DEFAULT_HANDS = (
    "allegro_right/allegro_rh.sdf",
    "leap_hand_urdf/leap_hand_right.urdf",
    "panda_gripper_urdf/panda_gripper_glb.urdf",
    "shadow_hand_mjcf/right_hand.xml",
    "robotiq_2f85_mjcf/2f85.xml",
)
#: The MuJoCo settings judged, by name.
SETTINGS: dict[str, MujocoParameters] = {
    "main": MujocoParameters(),
    "main_scaled": MujocoParameters(closing="scaled"),
    "paper": MujocoParameters.bodex_paper(),
    "paper_scaled": MujocoParameters.bodex_paper(closing="scaled"),
}
SETTING_TEXT = {
    "main": "MuJoCo main, planned closing",
    "main_scaled": "MuJoCo main, 0.9 q / 1.1 q",
    "paper": "MuJoCo BODex paper, planned closing",
    "paper_scaled": "MuJoCo BODex paper, 0.9 q / 1.1 q",
}


def judge_plan(
    planner: dg.GraspPlanner, obj: dg.GraspObject, n: int, k: int, seed: int
) -> dict[str, Any]:
    """Plan, then judge every returned grasp under drake_grasp's test and each MuJoCo
    setting: per grasp the verdicts, reasons, seconds and the MuJoCo closing motion."""
    wall0 = time.perf_counter()
    result = planner.plan(obj, n_fingers=n, num_grasps=k, seed=seed)
    plan_seconds = time.perf_counter() - wall0
    drake = simulate.verify_result(result, planner.hand, obj)
    closing = simulate.verify_result(
        result, planner.hand, obj, simulate.VerificationParameters(hold_closing=True)
    )
    judged = {
        name: verify_mujoco(result, planner.hand, obj, params) for name, params in SETTINGS.items()
    }
    grasps = []
    for i, g in enumerate(result.grasps):
        entry: dict[str, Any] = {
            "rank": g.rank,
            "drake": {
                "passed": bool(drake[i].passed),
                "reason": drake[i].reason,
                "seconds": drake[i].seconds,
            },
            "drake_closing": {
                "passed": bool(closing[i].passed),
                "reason": closing[i].reason,
                "seconds": closing[i].seconds,
                "close_translation": (
                    closing[i].closing.translation if closing[i].closing else math.nan
                ),
                "close_rotation_deg": (
                    closing[i].closing.rotation_deg if closing[i].closing else math.nan
                ),
            },
            "closing_offsets": g.closing_offsets,
        }
        for name, vs in judged.items():
            v = vs[i]
            entry[name] = {
                "passed": bool(v.passed),
                "reason": v.reason,
                "seconds": v.seconds,
                "start_rejected": v.reason.startswith("start check"),
                "close_translation": v.settle.translation,
                "close_rotation_deg": v.settle.rotation_deg,
                "close_within_thresholds": bool(v.settle.passed),
                "hold_translation": max(d.translation for d in v.directions),
                "hold_rotation_deg": max(d.rotation_deg for d in v.directions),
            }
        grasps.append(entry)
    return {
        "returned": len(result.grasps),
        "plan_seconds": plan_seconds,
        "grasps": grasps,
        "message": "" if result.grasps else result.refinement.message,
        "error": None,
    }


def _grasps(runs: list[dict[str, Any]], hand: str | None = None) -> list[dict[str, Any]]:
    return [g for r in runs if hand is None or r["hand"] == hand for g in r["grasps"]]


def _rate(passed: int, total: int) -> str:
    return f"{passed}/{total} ({100 * passed / total:.0f} %)" if total else "-"


def _median(values: list[float]) -> float:
    values = [v for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
    return statistics.median(values) if values else math.nan


def agreement(grasps: list[dict[str, Any]], setting: str, drake: str = "drake") -> dict[str, int]:
    """Counts of (Drake judge ``drake``, MuJoCo ``setting``) verdicts: both, only Drake, only
    MuJoCo, neither (over the grasps that have both verdicts)."""
    out = {"both": 0, "only_drake": 0, "only_mujoco": 0, "neither": 0}
    for g in grasps:
        if drake not in g:  # a run made before that judge existed
            continue
        d, m = g[drake]["passed"], g[setting]["passed"]
        out["both" if d and m else "only_drake" if d else "only_mujoco" if m else "neither"] += 1
    return out


def tables(data: dict[str, Any]) -> str:
    """The markdown tables: pass rates per hand, agreement, closing motion."""
    runs = data["runs"]
    labels = [h["label"] for h in data["hands"] if h.get("error") is None]
    lines = [
        "## Pass rates",
        "",
        "| hand | n | grasps | drake_grasp (Drake) | Drake, with the closing | "
        + " | ".join(SETTING_TEXT[s] for s in SETTINGS)
        + " |",
        "|---|---|---|---|---|" + "---|" * len(SETTINGS),
    ]
    for label in [*labels, None]:
        gs = _grasps(runs, label)
        ns = sorted({r["n"] for r in runs if label is None or r["hand"] == label})
        row = [
            label or "**all**",
            ",".join(map(str, ns)),
            str(len(gs)),
            _rate(sum(g["drake"]["passed"] for g in gs), len(gs)),
            _rate(
                sum(g["drake_closing"]["passed"] for g in gs if "drake_closing" in g),
                sum("drake_closing" in g for g in gs),
            ),
        ]
        row += [_rate(sum(g[s]["passed"] for g in gs), len(gs)) for s in SETTINGS]
        lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "## Agreement of drake_grasp's test with each MuJoCo setting (all hands)",
        "",
        "| Drake test | MuJoCo setting | both pass | only Drake | only MuJoCo | neither | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    every = _grasps(runs)
    for drake, text in (("drake", "at the contacts"), ("drake_closing", "with the closing")):
        for s in SETTINGS:
            a = agreement(every, s, drake)
            total = sum(a.values())
            agree = a["both"] + a["neither"]
            lines.append(
                f"| {text} | {SETTING_TEXT[s]} | {a['both']} | {a['only_drake']} | "
                f"{a['only_mujoco']} | {a['neither']} | {_rate(agree, total)} |"
            )
    lines += [
        "",
        "Per hand, main settings (planned closing): both / only Drake / only MuJoCo / neither "
        "(Drake at the contacts; with the closing)",
        "",
    ]
    for label in labels:
        a = agreement(_grasps(runs, label), "main")
        c = agreement(_grasps(runs, label), "main", "drake_closing")
        lines.append(
            f"- {label}: {a['both']} / {a['only_drake']} / {a['only_mujoco']} / {a['neither']}; "
            f"{c['both']} / {c['only_drake']} / {c['only_mujoco']} / {c['neither']}"
        )
    lines += [
        "",
        "## The object's motion during the closing (MuJoCo, before any disturbance)",
        "",
        "| setting | hand | median displacement | median rotation | closing past a "
        "threshold | of the failures: closing past a threshold | start check rejected |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in ("main", "main_scaled"):
        for label in [*labels, None]:
            gs = [g for g in _grasps(runs, label) if not g[s]["start_rejected"]]
            failed = [g for g in gs if not g[s]["passed"]]
            rejected = sum(g[s]["start_rejected"] for g in _grasps(runs, label))
            past = sum(not g[s]["close_within_thresholds"] for g in gs)
            past_failed = sum(not g[s]["close_within_thresholds"] for g in failed)
            lines.append(
                f"| {SETTING_TEXT[s]} | {label or '**all**'} | "
                f"{1000 * _median([g[s]['close_translation'] for g in gs]):.1f} mm | "
                f"{_median([g[s]['close_rotation_deg'] for g in gs]):.1f} deg | "
                f"{past}/{len(gs)} | {past_failed}/{len(failed)} | {rejected} |"
            )
    return "\n".join(lines)


def _header(data: dict[str, Any]) -> str:
    return (
        f"# Two judges: drake_grasp's Drake test and the DexGraspBench protocol in MuJoCo\n\n"
        f"{len(data['objects'])} YCB objects ({', '.join(data['objects'])}), "
        f"{len(data['hands'])} hands, K = {data['k']}, n = {data['fingers']} (or the hand's "
        f"count), seed {data['seed']}, {sum(data.get('elapsed', [0.0])):.0f} s wall, "
        f"drake_grasp {dg.__version__}; command: `{data['command']}`\n"
    )


def write_outputs(data: dict[str, Any], out: Path) -> str:
    """Print and write ``OUT.md`` (atomically) and ``OUT.json``; the markdown text."""
    text = _header(data) + "\n" + tables(data) + "\n"
    print(text)
    write_json_atomically(Path(f"{out}.json"), data)
    md = Path(f"{out}.md")
    tmp = md.with_name(f".{md.name}.tmp")
    tmp.write_text(text)
    tmp.replace(md)
    print(f"wrote {out}.md and {out}.json")
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--hands",
        nargs="+",
        type=Path,
        help="hand model files (default: the Allegro and the published hands MuJoCo loads)",
    )
    parser.add_argument("--objects", nargs="+", help="YCB name prefixes (default: all 20)")
    parser.add_argument("--quick", action="store_true", help=f"objects {' '.join(QUICK)} only")
    parser.add_argument(
        "--fingers",
        type=int,
        default=4,
        help="finger count, or the hand's when it has fewer (default 4)",
    )
    parser.add_argument("-k", "--grasps", type=int, default=3, help="grasps per plan (3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--out",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "judges",
        help="OUT.json and OUT.md (default benchmarks/results/judges)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="keep OUT.json's runs and skip their (hand, object)"
    )
    args = parser.parse_args(argv)
    paths = ycb_paths(list(QUICK) if args.quick and not args.objects else args.objects)
    if not paths:
        print(f"no YCB objects found in {YCB}", file=sys.stderr)
        return 2
    out_json = Path(f"{args.out}.json")
    previous: dict[str, Any] = {}
    if args.resume and out_json.exists():
        previous = json.loads(out_json.read_text())
    runs: list[dict[str, Any]] = previous.get("runs", [])
    done = {(r["hand"], r["object"]) for r in runs}
    hands, planners = load_hands(args.hands or [SHARED / "hands" / h for h in DEFAULT_HANDS])
    hands += [h for h in previous.get("hands", []) if h["label"] not in {g["label"] for g in hands}]
    data: dict[str, Any] = {
        "format": FORMAT,
        "hands": hands,
        "k": args.grasps,
        "fingers": args.fingers,
        "seed": args.seed,
        "objects": sorted({p.stem for p in paths} | set(previous.get("objects", []))),
        "command": "python benchmarks/judges.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "drake_params": simulate.VerificationParameters().to_dict(),
        "mujoco_params": {name: p.to_dict() for name, p in SETTINGS.items()},
        "runs": runs,
        "elapsed": list(previous.get("elapsed", [])),
        "complete": False,
    }
    elapsed_before = list(data["elapsed"])
    jobs = [(label, p) for label in planners for p in paths if (label, p.stem) not in done]
    start = time.perf_counter()
    objects: dict[Path, dg.GraspObject] = {}
    for i, (label, obj_path) in enumerate(jobs, start=1):
        planner = planners[label]
        n = min(args.fingers, len(planner.hand.fingers))
        run: dict[str, Any] = {"hand": label, "object": obj_path.stem, "n": n}
        try:
            if obj_path not in objects:
                objects[obj_path] = dg.load_object(obj_path, mass=YCB_MASSES.get(obj_path.stem))
            run.update(judge_plan(planner, objects[obj_path], n, args.grasps, args.seed))
        except KeyboardInterrupt:
            print(
                f"interrupted: {len(runs)} plans in {out_json}; rerun with --resume",
                file=sys.stderr,
            )
            return 130
        except Exception as error:  # one failing plan must not stop the benchmark
            run.update(
                {
                    "returned": 0,
                    "plan_seconds": math.nan,
                    "grasps": [],
                    "message": "",
                    "error": f"{type(error).__name__}: {error}",
                    "traceback": traceback.format_exc(limit=4),
                }
            )
        runs.append(run)
        data["elapsed"] = [*elapsed_before, time.perf_counter() - start]
        write_json_atomically(out_json, data)
        gs = run["grasps"]
        status = (
            f"error: {run['error']}"
            if run["error"]
            else (
                f"Drake {sum(g['drake']['passed'] for g in gs)}/{len(gs)}, "
                f"with the closing {sum(g['drake_closing']['passed'] for g in gs)}, "
                + ", ".join(f"{s} {sum(g[s]['passed'] for g in gs)}" for s in SETTINGS)
            )
        )
        print(
            f"[{i}/{len(jobs)}] {label} {obj_path.stem} n={n}: {status} "
            f"({time.perf_counter() - start:.0f} s)",
            flush=True,
        )
    data["complete"] = True
    write_outputs(data, args.out)
    return 0


__all__ = ["SETTINGS", "agreement", "hand_label", "judge_plan", "main", "tables"]

if __name__ == "__main__":
    sys.exit(main())
