"""Our MAVLink dialect: ids unused by every dialect pymavlink ships; the module is mavgen's."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import pytest

pytest.importorskip("pymavlink")

from aerospline.io.mavlink import generate  # noqa: E402
from aerospline.io.mavlink import generated as mavlink  # noqa: E402


def _ours() -> dict[int, str]:
    root = ET.parse(generate.XML_PATH).getroot()
    return {int(m.get("id")): m.get("name") for m in root.iter("message")}


def test_dialect_includes_common_and_defines_messages():
    root = ET.parse(generate.XML_PATH).getroot()
    assert [i.text for i in root.iter("include")] == ["common.xml"]
    names = set(_ours().values())
    assert {"AS_TRAJECTORY_PIECE", "AS_COORDINATION_STATE", "AS_TARGET_REPORT",
            "AS_PIECES_REQUEST", "AS_RETASK"} <= names


def test_message_ids_unused_by_every_shipped_dialect():
    ours = _ours()
    folder = generate.shipped_dialect_dir().parent
    xmls = sorted(folder.glob("v*/*.xml"))
    assert len(xmls) > 10  # the check must really see the shipped dialects
    for path in xmls:
        used = {int(i) for i in re.findall(r'<message\s+id="(\d+)"', path.read_text())}
        clash = sorted(set(ours) & used)
        assert not clash, f"{path.name} uses {clash}"


def test_generated_module_is_mavgens_output_of_the_xml():
    assert generate.MODULE_PATH.read_text(encoding="utf-8") == generate.generate_text()


def test_generated_module_knows_our_messages_and_common():
    for mid, name in _ours().items():
        assert mavlink.mavlink_map[mid].msgname == name
    assert mavlink.MAVLINK_MSG_ID_HEARTBEAT == 0
    assert mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET == 82
