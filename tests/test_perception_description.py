"""Scene descriptions (the YAML analogue of Listing 1): loading and validation."""

from __future__ import annotations

import pytest

from expert.perception import SceneDescription, load_description, parse_description


def test_default_matches_listing_1() -> None:
    d = load_description()
    assert d.plane_name == "table" and d.volume_name == "tabletop" and d.object_name == "object"
    assert d.shapes == ("sphere", "box", "cylinder")
    assert d.precluster_distance == pytest.approx(0.03) and d.precluster_min_points == 50
    assert (d.bs_diameter.lo, d.bs_diameter.hi) == pytest.approx((0.02, 0.35))
    for r in d.extents:
        assert (r.lo, r.hi) == pytest.approx((0.02, 0.30))
    # the file and the dataclass defaults agree, so a partial description means the same thing
    assert d == SceneDescription()


def test_units_and_partial_descriptions() -> None:
    d = parse_description(
        {
            "object": {
                "precluster": {"distance": "25 mm"},
                "constraints": {"extents": {"z": [0.01, "0.5m"]}},
            },
            "volume": {"clearance": "1cm"},
        }
    )
    assert d.precluster_distance == pytest.approx(0.025)
    assert (d.extents[2].lo, d.extents[2].hi) == pytest.approx((0.01, 0.5))
    assert d.extents[0].hi == pytest.approx(0.30)  # untouched axes keep the default
    assert d.clearance == pytest.approx(0.01)
    assert parse_description({"object": {"shapes": "sphere box"}}).shapes == ("sphere", "box")


def test_yaml_text_and_file(tmp_path) -> None:
    text = "object:\n  shapes: [cylinder]\n  precluster: {distance: 2cm, min_points: 30}\n"
    assert load_description(text).shapes == ("cylinder",)
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    d = load_description(path)
    assert d.precluster_min_points == 30 and d.precluster_distance == pytest.approx(0.02)
    assert load_description(str(path)) == d


@pytest.mark.parametrize(
    "data, key, allowed",
    [
        ({"objects": {}}, "'objects'", "['plane', 'volume', 'object', 'fitting', 'target']"),
        ({"object": {"precluster": {"eps": 0.03}}}, "'object.precluster.eps'", "['distance', 'min_points']"),
        ({"object": {"constraints": {"extents": {"w": [0.02, 0.3]}}}}, "extents.w", "['x', 'y', 'z']"),
        ({"object": {"shapes": ["sphere", "cone"]}}, "object.shapes", "['sphere', 'box', 'cylinder']"),
        ({"object": {"in": "shelf"}}, "object.in", "['tabletop']"),
        ({"volume": {"outside_of": "floor"}}, "volume.outside_of", "['table']"),
    ],
)
def test_unknown_names_are_reported_with_the_allowed_values(data: dict, key: str, allowed: str) -> None:
    with pytest.raises(ValueError) as err:
        parse_description(data)
    assert key in str(err.value) and allowed in str(err.value)


@pytest.mark.parametrize(
    "data, key",
    [
        ({"object": {"constraints": {"bs_diameter": ["35cm", "2cm"]}}}, "object.constraints.bs_diameter"),
        ({"object": {"constraints": {"bs_diameter": [0.02]}}}, "object.constraints.bs_diameter"),
        ({"object": {"precluster": {"distance": "3 furlongs"}}}, "object.precluster.distance"),
        ({"object": {"precluster": {"distance": -0.03}}}, "object.precluster.distance"),
        ({"object": {"precluster": {"min_points": 2}}}, "object.precluster.min_points"),
        ({"object": {"precluster": {"min_points": True}}}, "object.precluster.min_points"),
        ({"object": {"shapes": []}}, "object.shapes"),
        ({"plane": {"distance": float("nan")}}, "plane.distance"),
        ({"plane": {"name": ""}}, "plane.name"),
        ({"fitting": {"min_coverage": 1.5}}, "fitting.min_coverage"),
        ({"volume": {"clearance": "50cm"}}, "volume.clearance"),
        ({"plane": []}, "plane"),
    ],
)
def test_bad_values_name_the_key(data: dict, key: str) -> None:
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        parse_description(data)


def test_not_a_mapping_or_not_yaml() -> None:
    with pytest.raises(ValueError, match="mapping"):
        load_description("- sphere\n- box\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_description("object: {shapes: [sphere\n")
    with pytest.raises(ValueError, match="expected None, a path"):
        load_description(42)


def test_packaged_sparse_description() -> None:
    from expert.perception.description import SPARSE_DESCRIPTION, packaged

    d = load_description(packaged(SPARSE_DESCRIPTION))
    assert d.precluster_min_points == 15 and d.coverage_distance == pytest.approx(0.025)
    assert d.shapes == load_description().shapes
    with pytest.raises(ValueError, match="allowed values"):
        packaged("shelf.yaml")
