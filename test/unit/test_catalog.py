"""The object catalog a live system reads instead of /take/info."""

from __future__ import annotations

from pathlib import Path

import pytest

from ego_pose_ros.scene.catalog import (CatalogError, catalog_from_recordings, load_catalog,
                                        write_catalog)

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "bags" / "samples").glob("take_*"))


def test_the_shipped_catalog_is_the_samples_objects_without_their_poses(tmp_path):
    shipped = load_catalog(ROOT / "config" / "objects.yaml")
    assert [o["name"] for o in shipped] == ["chair", "box", "obstacle_0", "obstacle_1",
                                            "obstacle_2", "obstacle_3"]
    assert all("position" not in o and "yaw" not in o for o in shipped)
    made = catalog_from_recordings(SAMPLES)  # what `ego_pose object-catalog` writes
    assert made == shipped
    write_catalog(tmp_path / "c.yaml", made, "# a header")
    assert load_catalog(tmp_path / "c.yaml") == made


@pytest.mark.parametrize("text, message", [
    ("objects: 3", "expected a list of objects"),
    ("- {name: a, kind: table}", "kind 'table'"),
    ("- {name: a, kind: box, marker_id: 3, marker_centre: [0, 0, 0], "
     "marker_normal: [1, 0, 0], parts: [{centre: [0, 0, 0], half: [1, 1, 1]}]}",
     "marker_size"),
    ("[", "not YAML"),
])
def test_a_bad_catalog_is_named(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CatalogError, match=message):
        load_catalog(path)


def test_two_objects_of_one_name_are_refused(tmp_path):
    one = load_catalog(ROOT / "config" / "objects.yaml")[0]
    with pytest.raises(CatalogError, match="two objects are named 'chair'"):
        write_catalog(tmp_path / "c.yaml", [one, one])
    assert not (tmp_path / "c.yaml").exists()
