"""Hand descriptions derived from model files (drake_grasp.hand)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ALLEGRO, REPO, require
from hand_reference import aperture_from_link_lengths

from drake_grasp import hands as hand_module
from drake_grasp.errors import HandModelError
from drake_grasp.hands import __main__ as hands_cli
from drake_grasp.hands import cache as hand_cache
from drake_grasp.hands import load_hand
from drake_grasp.hands import loader as hand_loader
from drake_grasp.hands.model_facts import JointCoupling
from drake_grasp.hands.shipped_models import MODEL_DIR, SHIPPED_HANDS, TEST_FORMAT_HAND

DATA = Path(__file__).resolve().parent / "data"
pytestmark = pytest.mark.usefixtures("private_cache")


@pytest.mark.parametrize("name", sorted(SHIPPED_HANDS))
def test_shipped_hand_description(name):
    spec = SHIPPED_HANDS[name]
    hand = load_hand(MODEL_DIR / f"{name}.sdf")
    assert hand.num_fingers == len(spec.fingers)
    assert hand.thumb.tip_body == "thumb_distal" and hand.thumb.is_thumb
    assert hand.detection["thumb"] in ("opposition", "name")
    assert list(hand.finger_names) == [f.name for f in spec.fingers]
    assert hand.parameters.num_fingers == len(spec.fingers)
    np.testing.assert_allclose(hand.palm_normal, [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(hand.forward_axis, [0, 0, 1], atol=1e-6)
    for finger, fspec in zip(hand.fingers, spec.fingers, strict=True):
        assert finger.radius == pytest.approx(fspec.tip_radius, abs=1e-9)
        np.testing.assert_allclose(
            finger.sphere_center, [0, 0, fspec.lengths[2] - fspec.tip_radius], atol=1e-9
        )
        expected_pad = [0, -1, 0] if fspec.is_thumb else [1, 0, 0]
        np.testing.assert_allclose(finger.pad_normal, expected_pad, atol=1e-9)
        if not fspec.is_thumb:
            reference = aperture_from_link_lengths(spec, fspec.name)
            assert hand.apertures[fspec.name] == pytest.approx(reference, rel=0.05)
    assert hand.parameters.max_aperture == pytest.approx(max(hand.apertures.values()), abs=1e-6)
    # The palm overlaps every proximal link and the thumb metacarpal at rest.
    for f in hand.fingers:
        first = f.chain_bodies[1]
        assert tuple(sorted(("palm", first))) in hand.collision_filter_pairs
    assert hand.touching_at_rest == ()


def test_allegro_without_override():
    hand = load_hand(require(ALLEGRO))
    assert hand.num_fingers == 4
    assert hand.thumb.tip_body.startswith("algr_rh_th")
    assert hand.detection["thumb"] == "opposition"
    assert hand.palm_body == "algr_rh_palm"
    names = {f.name: f.tip_body for f in hand.fingers}
    assert names == {
        "thumb": "algr_rh_th_ds",
        "index": "algr_rh_if_ds",
        "middle": "algr_rh_mf_ds",
        "ring": "algr_rh_rf_ds",
    }
    for f in hand.fingers:
        assert abs(f.radius - 0.012) <= 0.002
        assert f.tip_geometry == "sphere"
    np.testing.assert_allclose(hand.thumb.sphere_center, [0, 0, 0.0423], atol=1e-9)
    np.testing.assert_allclose(hand.finger("index").sphere_center, [0, 0, 0.0267], atol=1e-9)
    assert len(hand.joint_names) == 16
    assert hand.palm_normal[0] > 0.99  # the Allegro's fingers curl towards +x
    assert 0.1 < hand.parameters.max_aperture < 0.4


def _compare(a, b):
    assert a.finger_names == b.finger_names
    for fa, fb in zip(a.fingers, b.fingers, strict=True):
        assert fa.tip_body == fb.tip_body and fa.is_thumb == fb.is_thumb
        assert fa.radius == pytest.approx(fb.radius, abs=1e-9)
        np.testing.assert_allclose(fa.sphere_center, fb.sphere_center, atol=1e-7)
        np.testing.assert_allclose(fa.pad_normal, fb.pad_normal, atol=1e-7)
        assert set(fa.joint_names) == set(fb.joint_names)
    assert a.palm_body == b.palm_body
    np.testing.assert_allclose(a.palm_normal, b.palm_normal, atol=1e-6)
    np.testing.assert_allclose(a.palm_center, b.palm_center, atol=1e-6)
    limits_a = dict(zip(a.joint_names, zip(a.joint_lower, a.joint_upper, strict=True), strict=True))
    limits_b = dict(zip(b.joint_names, zip(b.joint_lower, b.joint_upper, strict=True), strict=True))
    assert limits_a.keys() == limits_b.keys()
    for k in limits_a:
        np.testing.assert_allclose(limits_a[k], limits_b[k], atol=1e-6)
    pa, pb = a.parameters.to_dict(), b.parameters.to_dict()
    for key in pa:
        if pa[key] is None or pb[key] is None or isinstance(pa[key], str):
            assert pa[key] == pb[key], key
        else:
            assert pa[key] == pytest.approx(pb[key], rel=0.03), key
    assert set(a.collision_filter_pairs) == set(b.collision_filter_pairs)


@pytest.mark.parametrize("suffix", [".urdf", ".xml"])
def test_urdf_and_mjcf_copies_give_the_same_description(suffix):
    sdf = load_hand(MODEL_DIR / f"{TEST_FORMAT_HAND.name}.sdf")
    other = load_hand(DATA / f"{TEST_FORMAT_HAND.name}{suffix}")
    assert other.model_format == ("urdf" if suffix == ".urdf" else "mjcf")
    _compare(sdf, other)


def test_floating_base_and_postures():
    hand = load_hand(MODEL_DIR / "three_finger_hand.sdf")
    assert hand.floating_base_joint == hand_module.FLOATING_BASE_JOINT
    assert np.all(hand.rest_posture >= hand.joint_lower)
    assert np.all(hand.rest_posture <= hand.joint_upper)
    np.testing.assert_allclose(hand.relaxed_posture, (hand.joint_lower + hand.joint_upper) / 2)
    assert np.all(hand.effort_limits > 0) and np.all(np.isfinite(hand.effort_limits))


def test_subset_parameters_and_too_many_fingers():
    hand = load_hand(MODEL_DIR / "human_hand.sdf")
    three = hand.parameters_for(3)
    assert three.num_fingers == 3
    assert three.max_aperture == pytest.approx(
        max(hand.apertures["index"], hand.apertures["middle"]), abs=1e-6
    )
    assert load_hand(MODEL_DIR / "human_hand.sdf", num_fingers=2).parameters.num_fingers == 2
    with pytest.raises(HandModelError, match="fewer than the 5"):
        load_hand(MODEL_DIR / "four_finger_hand.sdf", num_fingers=5)


def test_second_load_is_cached(monkeypatch, tmp_path):
    """The analysis runs once: a second load is answered by the memory cache, and with that
    emptied by the disk cache (benchmarks/timing.py measures what it saves)."""
    monkeypatch.setenv("DRAKE_GRASP_CACHE", str(tmp_path))
    analysed = []
    describe = hand_loader._describe

    def counting_describe(*args, **kwargs):
        analysed.append(args[0])
        return describe(*args, **kwargs)

    monkeypatch.setattr(hand_loader, "_describe", counting_describe)
    monkeypatch.setattr(hand_cache, "_memory_cache", {})
    monkeypatch.setattr(hand_loader, "_memory_cache", hand_cache._memory_cache)
    path = MODEL_DIR / "four_finger_hand.sdf"
    first = load_hand(path)
    assert analysed == [path]
    assert hand_cache.cache_file(first.cache_key).exists()
    from_memory = load_hand(path)
    hand_cache._memory_cache.clear()
    from_disk = load_hand(path)
    assert analysed == [path]  # neither parsed nor analysed again
    for again in (from_memory, from_disk):
        assert again.cache_key == first.cache_key
        _compare(first, again)
    # Without the cache, the model is analysed afresh.
    load_hand(path, use_cache=False)
    assert analysed == [path, path]


def test_override_and_its_template(tmp_path):
    hand = load_hand(MODEL_DIR / "two_finger_pinch.sdf")
    text = hand.overrides_toml()
    assert 'thumb = "thumb_distal"' in text
    swapped = load_hand(
        MODEL_DIR / "two_finger_pinch.sdf",
        {"thumb": "index_distal", "names": {"thumb_distal": "pointer", "index_distal": "thumb"}},
    )
    assert swapped.thumb.tip_body == "index_distal"
    assert swapped.detection["thumb"] == "override"
    assert swapped.finger_names == ("thumb", "pointer")
    file = tmp_path / "o.toml"
    file.write_text(text.replace("[names]", "[names]\n"))
    assert load_hand(MODEL_DIR / "two_finger_pinch.sdf", file).thumb.tip_body == "thumb_distal"
    with pytest.raises(HandModelError, match="unknown hand override"):
        load_hand(MODEL_DIR / "two_finger_pinch.sdf", {"thumbs": "x"})
    with pytest.raises(HandModelError, match="does not have"):
        load_hand(MODEL_DIR / "two_finger_pinch.sdf", {"thumb": "nope"})
    # One fingertip is no hand (it crashed deep in the analysis with a numpy ValueError).
    with pytest.raises(HandModelError, match="at least two fingers"):
        load_hand(MODEL_DIR / "two_finger_pinch.sdf", {"fingers": ["index_distal"]})


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(HandModelError, match="not found"):
        load_hand(tmp_path / "missing.sdf")
    bad = tmp_path / "hand.step"
    bad.write_text("x")
    with pytest.raises(HandModelError, match="unknown hand model format"):
        load_hand(bad)
    broken = tmp_path / "broken.sdf"
    broken.write_text("<sdf><model name='a'>")
    with pytest.raises(HandModelError, match="not well-formed"):
        load_hand(broken)
    wrong_root = tmp_path / "wrong.urdf"
    wrong_root.write_text("<sdf version='1.9'/>")
    with pytest.raises(HandModelError, match="not a URDF"):
        load_hand(wrong_root)
    invalid = tmp_path / "invalid.sdf"
    invalid.write_text(
        "<sdf version='1.9'><model name='m'><link name='a'/>"
        "<joint name='j' type='revolute'><parent>a</parent><child>zz</child>"
        "</joint></model></sdf>"
    )
    with pytest.raises(HandModelError, match="Drake could not parse"):
        load_hand(invalid)


def test_model_without_fingers():
    with pytest.raises(HandModelError, match="no recognisable finger chains"):
        load_hand(DATA / "no_fingers.sdf")


def test_mjcf_with_stl_mesh_is_converted(tmp_path):
    import shutil

    import trimesh

    shutil.copy(DATA / "stl_mesh.xml", tmp_path / "stl_mesh.xml")
    (tmp_path / "meshes").mkdir()
    box = trimesh.creation.box([0.03, 0.06, 0.06])
    box.apply_translation([0, 0, 0.03])
    box.export(tmp_path / "meshes" / "palm.stl")
    hand = load_hand(tmp_path / "stl_mesh.xml")
    assert hand.num_fingers == 2
    assert hand.parse_path != (tmp_path / "stl_mesh.xml")
    assert any("STL" in n for n in hand.notes)
    # The palm centre comes from the converted mesh's geometry.
    assert hand.palm_center[2] == pytest.approx(0.03, abs=1e-3)


def test_unreadable_mesh_format(tmp_path):
    text = (DATA / "stl_mesh.xml").read_text().replace("palm.stl", "palm.dae")
    (tmp_path / "dae.xml").write_text(text)
    with pytest.raises(HandModelError, match="convert it to OBJ"):
        load_hand(tmp_path / "dae.xml")
    missing = (DATA / "stl_mesh.xml").read_text()
    (tmp_path / "nostl.xml").write_text(missing)
    with pytest.raises(HandModelError, match="mesh file not found"):
        load_hand(tmp_path / "nostl.xml")


def test_zero_mass_mjcf_is_patched(tmp_path):
    # In a subprocess: without the patch Drake aborts the whole process.
    code = (
        "from drake_grasp.hands import load_hand; "
        f"h = load_hand({str(DATA / 'zero_mass.xml')!r}); "
        "print(h.num_fingers, any('zero-mass' in n for n in h.notes))"
    )
    env = {**os.environ, "DRAKE_GRASP_CACHE": str(tmp_path)}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO, timeout=120
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split() == ["2", "True"]


def test_cli_prints_description_and_template(capsys):
    assert hands_cli.main([str(MODEL_DIR / "three_finger_hand.sdf")]) == 0
    out = capsys.readouterr().out
    assert "3 fingers" in out and "[tips.thumb_distal]" in out
    assert hands_cli.main([str(DATA / "no_fingers.sdf")]) == 2


# The steps of hand_loader._describe that are pure computations, with known answers.


def test_sampling_limits_close_unbounded_joints_at_pi():
    lower, upper = hand_loader._sampling_limits(
        np.array([-np.inf, -1.0, 0.0]), np.array([np.inf, 1.0, np.inf])
    )
    np.testing.assert_array_equal(lower, [-np.pi, -1.0, 0.0])
    np.testing.assert_array_equal(upper, [np.pi, 1.0, np.pi])


def test_couplings_resolve_in_chains_and_clip():
    # c follows b, b follows a: listed follower-first, so one pass is not enough.
    couplings = [JointCoupling("c", "b", -1.0), JointCoupling("b", "a", 2.0, 0.1)]
    index_of = {"a": 0, "b": 1, "c": 2}
    lower, upper = -np.ones(3), np.ones(3)
    q = hand_loader._with_couplings([0.3, 0.0, 0.0], couplings, index_of, lower, upper)
    np.testing.assert_allclose(q, [0.3, 0.7, -0.7])
    q = hand_loader._with_couplings([0.6, 0.0, 0.0], couplings, index_of, lower, upper)
    np.testing.assert_allclose(q, [0.6, 1.0, -1.0])  # b = 1.3 clipped, c from the clipped b


def test_finger_names_by_count_and_override():
    names = hand_loader._finger_names
    assert names("t", ["a", "b"], {}) == {"t": "thumb", "a": "index", "b": "middle"}
    assert list(names("t", ["a", "b", "c"], {}).values()) == ["thumb", "index", "middle", "ring"]
    assert list(names("t", list("abcdef"), {}).values())[1:] == [
        "index", "middle", "ring", "little", "finger_5", "finger_6"
    ]  # fmt: skip
    assert names("t", ["a", "b"], {"a": "pointer"})["a"] == "pointer"
    with pytest.raises(HandModelError, match="unique"):
        names("t", ["a", "b"], {"a": "thumb"})


def test_fingers_ordered_across_the_palm_from_the_thumb_side():
    bases = {
        "t": np.array([0.02, 0.03, 0.0]),
        "i": np.array([0.0, 0.02, 0.0]),
        "m": np.array([0.0, -0.02, 0.0]),
        "r": np.array([0.0, -0.05, 0.0]),
    }
    lateral = np.array([0.0, -1.0, 0.0])
    assert hand_loader._across_palm(bases, "t", ["r", "i", "m"], lateral) == ["i", "m", "r"]
    bases["t"] = np.array([0.02, -0.08, 0.0])  # the thumb on the other side
    assert hand_loader._across_palm(bases, "t", ["i", "r", "m"], lateral) == ["r", "m", "i"]
    bases["t"] = np.array([0.02, 0.0, 0.0])  # in the middle: as if on the +lateral side
    assert hand_loader._across_palm(bases, "t", ["i", "m"], lateral) == ["m", "i"]


def _rest(centers, normals, bases):
    """A hand_loader._RestPads of these lists (tip -> vector)."""

    def arrays(vectors):
        return {t: np.array(v, float) for t, v in vectors.items()}

    return hand_loader._RestPads(arrays(centers), arrays(normals), arrays(bases))


def test_palm_axes_of_a_hand():
    # Forward from the fingers' bases to their tips (the thumb left out), the normal from
    # their pads with its part along forward dropped.
    rest = _rest(
        {"t": [0.03, 0.03, 0.05], "i": [0.0, 0.02, 0.1], "m": [0.0, -0.02, 0.1]},
        {"t": [-1, 0, 0], "i": [0.6, 0, 0.8], "m": [0.6, 0, 0.8]},
        {"t": [0.02, 0.03, 0], "i": [0, 0.02, 0], "m": [0, -0.02, 0]},
    )
    notes, detection = [], {}
    forward, normal = hand_loader._palm_axes(rest, "t", ["i", "m"], {}, Path("m"), notes, detection)
    np.testing.assert_allclose(forward, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(normal, [1, 0, 0], atol=1e-12)
    assert detection == {"forward_axis": "auto", "palm_normal": "auto"} and notes == []
    X = hand_loader._palm_frame(forward, normal, np.array([0.01, 0.0, 0.02]))
    np.testing.assert_allclose(X[:3, :3], [[0, 0, 1], [0, -1, 0], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(X[:3, 3], [0.01, 0.0, 0.02])
    assert np.linalg.det(X[:3, :3]) == pytest.approx(1.0)
    # Pads along the fingers: no normal.
    rest.normals.update(i=np.array([0.0, 0.0, 1.0]), m=np.array([0.0, 0.0, 1.0]))
    with pytest.raises(HandModelError, match="palm normal is undefined"):
        hand_loader._palm_axes(rest, "t", ["i", "m"], {}, Path("m"), [], {})
    forward, normal = hand_loader._palm_axes(
        rest, "t", ["i", "m"], {"palm_normal": [2, 0, 0.5]}, Path("m"), [], {}
    )
    np.testing.assert_allclose(normal, [1, 0, 0], atol=1e-12)  # the override's, made normal


def test_palm_axes_of_a_gripper_approach_along_its_fingers():
    # Jaws at -y and +y, pads facing each other, fingers along z: the approach axis is z and
    # forward is normal to the jaw line.
    rest = _rest(
        {"a": [0, -0.04, 0.1], "b": [0, 0.04, 0.1]},
        {"a": [0, 1, 0], "b": [0, -1, 0]},
        {"a": [0, -0.04, 0], "b": [0, 0.04, 0]},
    )
    np.testing.assert_allclose(hand_loader._jaw_line(rest.centers, rest.normals, "a"), [0, 1, 0])
    notes, detection = [], {}
    forward, normal = hand_loader._palm_axes(rest, "a", ["b"], {}, Path("m"), notes, detection)
    np.testing.assert_allclose(forward, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(normal, [0, 0, 1], atol=1e-12)
    assert detection["palm_normal"] == "gripper" and "gripper" in notes[0]
    # Fingers tilted towards a jaw: the approach axis is their direction off the jaw line.
    forward, normal = hand_loader._gripper_axes(np.array([0, 0.6, 0.8]), np.array([0, 1, 0]))
    np.testing.assert_allclose(forward, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(normal, [0, 0, 0.8], atol=1e-12)
    # Pads 50 degrees off the line between them are not jaws.
    c, s = np.cos(np.radians(50)), np.sin(np.radians(50))
    rest.normals["a"] = np.array([0, c, s])
    assert hand_loader._jaw_line(rest.centers, rest.normals, "a") is None
