"""The shipped PLC and robot programmes are package data: an installed (non-editable) wheel puts
plc_programs/ beside gateway/ in site-packages, where `gateway plc run` looks for its default DIR."""

from __future__ import annotations

import tomllib
from pathlib import Path

import gateway
from gateway.st import Library
from gateway.st.rehearsal import DEFAULT_PROGRAM_DIR

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_ST = {"FB_GatewayAction.st", "FB_ModbusClient.st", "F_ActionTimeout.st", "GVL_Gateway.st",
              "GVL_LineCell.st", "PRG_LineCell.st"}


def test_the_default_programme_directory_lies_beside_the_gateway_package_and_holds_the_st_files() -> None:
    # the same relation in a checkout (the repository root) and in a wheel (site-packages)
    assert DEFAULT_PROGRAM_DIR == Path(gateway.__file__).resolve().parents[1] / "plc_programs" / "iec61131"
    assert DEFAULT_PROGRAM_DIR.is_dir()
    assert {p.name for p in DEFAULT_PROGRAM_DIR.glob("*.st")} == SHIPPED_ST
    assert [p.name for p in Library.load_dir(DEFAULT_PROGRAM_DIR).pous.values()
            if p.node is not None and p.kind == "program"] == ["PRG_LineCell"]


def test_every_file_under_plc_programs_is_in_the_wheel() -> None:
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "plc_programs*" in setuptools["packages"]["find"]["include"]
    folder = ROOT / "plc_programs"
    packaged = {p for pattern in setuptools["package-data"]["plc_programs"] for p in folder.glob(pattern)}
    shipped = {p for p in folder.rglob("*") if p.is_file()}
    assert shipped and shipped <= packaged, sorted(str(p.relative_to(folder)) for p in shipped - packaged)
    assert set(DEFAULT_PROGRAM_DIR.glob("*.st")) <= packaged
