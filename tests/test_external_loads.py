"""OpenSim ExternalLoads XML: the Rajagopal files read and applied, hostile and wrong files refused."""

from __future__ import annotations

import time

import pytest

from mocap_id.errors import InputFileError, MissingFieldError, ValidationError
from mocap_id.io.external_loads import apply_external_loads, read_external_loads, read_ground_reactions
from mocap_id.io.opensim import read_grf_mot


def _loads(tmp_path, forces: str, name="l.xml", prolog=""):
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0" encoding="UTF-8" ?>\n{prolog}<OpenSimDocument Version="30000">'
                 f'<ExternalLoads name="x"><objects>{forces}</objects><groups />'
                 "<datafile>g.mot</datafile></ExternalLoads></OpenSimDocument>", encoding="utf-8")
    return p


def _force(name="F", body="calcn_r", fid="ground_force_r_v", pid="ground_force_r_p", tid="ground_torque_r_",
           f_in="ground", p_in="ground"):
    return (f'<ExternalForce name="{name}"><applied_to_body>{body}</applied_to_body>'
            f"<force_expressed_in_body>{f_in}</force_expressed_in_body>"
            f"<point_expressed_in_body>{p_in}</point_expressed_in_body>"
            f"<force_identifier>{fid}</force_identifier><point_identifier>{pid}</point_identifier>"
            f"<torque_identifier>{tid}</torque_identifier></ExternalForce>")


@pytest.mark.parametrize("trial,sets", [("walk", {"r": "right", "l": "left"}), ("run", {"R": "right", "L": "left"})])
def test_rajagopal_external_loads_put_each_set_on_its_foot(raj, trial, sets):
    loads = read_external_loads(raj / "ID" / f"grf_{trial}.xml")
    assert [f.body for f in loads.forces] == ["calcn_r", "calcn_l"]
    assert [f.foot for f in loads.forces] == ["right", "left"]
    assert loads.datafile == f"../ExpData/grf_{trial}.mot"
    g = read_ground_reactions(raj / "ExpData" / f"grf_{trial}.mot", raj / "ID" / f"grf_{trial}.xml")
    assert g.metadata["plate_feet"] == sets
    assert g.metadata["plate_feet_source"].endswith(f"grf_{trial}.xml")
    assert [p.name for p in g.force_plates] == list(sets)


def test_a_set_the_file_does_not_name_is_dropped_and_a_missing_one_is_an_error(raj, tmp_path):
    only_left = _loads(tmp_path, _force(name="Left", body="calcn_l", fid="ground_force_l_v",
                                        pid="ground_force_l_p", tid="ground_torque_l_"))
    g = read_ground_reactions(raj / "ExpData" / "grf_walk.mot", only_left)
    assert [p.name for p in g.force_plates] == ["l"] and g.metadata["external_loads"]["sets_not_used"] == ["r"]
    wrong = _loads(tmp_path, _force(fid="1_ground_force_v"), name="w.xml")
    with pytest.raises(MissingFieldError, match=r"names columns 1_ground_force_vx/y/z that are not one force set"):
        read_ground_reactions(raj / "ExpData" / "grf_walk.mot", wrong)


@pytest.mark.parametrize("kw,match,err", [
    ({"body": "pelvis"}, r"applied to body 'pelvis'; this tool applies ground reactions to the feet only",
     ValidationError),
    ({"f_in": "calcn_r"}, r"force_expressed_in_body = 'calcn_r'; only 'ground'", ValidationError),
    ({"p_in": "tibia_r"}, r"point_expressed_in_body = 'tibia_r'; only 'ground'", ValidationError),
    ({"fid": ""}, r"has no force_identifier", MissingFieldError),
])
def test_what_a_planar_tool_cannot_honour_is_refused_by_name(tmp_path, kw, match, err):
    with pytest.raises(err, match=match):
        read_external_loads(_loads(tmp_path, _force(**kw)))


def test_two_forces_on_one_foot_are_refused(tmp_path):
    p = _loads(tmp_path, _force(name="A") + _force(name="B", fid="x_v", pid="x_p"))
    with pytest.raises(ValidationError, match=r"'A' and 'B' have the same foot 'right'"):
        read_external_loads(p)


def test_a_disabled_force_is_skipped_as_opensim_skips_it(tmp_path):
    f = _force(name="Off", body="calcn_l").replace("<applied_to_body>", "<isDisabled>true</isDisabled>"
                                                                      "<applied_to_body>")
    loads = read_external_loads(_loads(tmp_path, _force() + f))
    assert [x.name for x in loads.forces] == ["F"] and loads.disabled == ("Off",)


def test_billion_laughs_fails_fast_without_expanding(tmp_path):
    ents = '<!ENTITY lol "lol">' + "".join(
        f'<!ENTITY lol{i} "{"&lol%s;" % ("" if i == 1 else i - 1) * 10}">' for i in range(1, 10))
    p = tmp_path / "bomb.xml"
    p.write_text(f'<?xml version="1.0"?><!DOCTYPE lolz [{ents}]><OpenSimDocument><ExternalLoads name="&lol9;">'
                 "</ExternalLoads></OpenSimDocument>", encoding="utf-8")
    t0 = time.perf_counter()
    with pytest.raises(InputFileError, match=r"declares a DTD or entities .*refused"):
        read_external_loads(p)
    # expanding it would take 10^9 copies (gigabytes); refusing it is immediate. 1 s is generous on a loaded CI.
    assert time.perf_counter() - t0 < 1.0


def test_an_external_entity_is_never_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOPSECRET", encoding="utf-8")
    p = tmp_path / "xxe.xml"
    p.write_text(f'<?xml version="1.0"?><!DOCTYPE d [<!ENTITY x SYSTEM "file://{secret}">]>'
                 '<OpenSimDocument><ExternalLoads name="a"><objects><ExternalForce name="F">'
                 "<applied_to_body>&x;</applied_to_body></ExternalForce></objects></ExternalLoads>"
                 "</OpenSimDocument>", encoding="utf-8")
    with pytest.raises(InputFileError) as e:
        read_external_loads(p)
    # refused at the declaration, before any entity is resolved: the file's content never reaches the message
    assert "refused" in str(e.value) and "TOPSECRET" not in str(e.value)


def test_not_xml_and_not_external_loads_are_one_line_errors(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<OpenSimDocument><ExternalLoads>", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"is not well-formed XML"):
        read_external_loads(bad)
    other = tmp_path / "model.xml"
    other.write_text("<OpenSimDocument><Model name='m'/></OpenSimDocument>", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"no <ExternalLoads> element"):
        read_external_loads(other)


def test_apply_external_loads_keeps_the_plates_unchanged(raj):
    grf = read_grf_mot(raj / "ExpData" / "grf_walk.mot")
    g = apply_external_loads(grf, read_external_loads(raj / "ID" / "grf_walk.xml"))
    # the same arrays, only selected and labelled: nothing is recomputed
    assert g.force_plates[0] is grf.force_plates[0] and g.time is grf.time
