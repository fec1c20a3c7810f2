"""The MAVLink 2 link of the flying system (docs/flying-system.md).

- ``aerospline.xml``: our dialect (includes ``common.xml``); ``generated``: the Python module
  pymavlink's generator makes of it (``python -m aerospline.io.mavlink.generate``).
- :class:`Link`: one signed UDP endpoint with counters, artificial loss and outages.
- :mod:`~aerospline.io.mavlink.codec`: pieces, coordination states and reports <-> messages.
"""

from aerospline.io.mavlink import generated as dialect
from aerospline.io.mavlink.codec import (
    LEG_KINDS,
    REPORT_KINDS,
    WirePiece,
    coordination_message,
    piece_from_message,
    piece_message,
    report_kind,
    target_report_message,
)
from aerospline.io.mavlink.link import (
    KEY_BYTES,
    KEY_FILE_NAME,
    REJECT_REASONS,
    Link,
    LinkCounters,
    load_key,
    mission_key,
    parse_udp_address,
    signing_timestamp_now,
    write_link_json,
    write_new_key,
)

__all__ = [
    "KEY_BYTES",
    "KEY_FILE_NAME",
    "LEG_KINDS",
    "REJECT_REASONS",
    "REPORT_KINDS",
    "Link",
    "LinkCounters",
    "WirePiece",
    "coordination_message",
    "dialect",
    "load_key",
    "mission_key",
    "parse_udp_address",
    "piece_from_message",
    "piece_message",
    "report_kind",
    "signing_timestamp_now",
    "target_report_message",
    "write_link_json",
    "write_new_key",
]
