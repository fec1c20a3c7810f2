"""Reading a viewer page's embedded data in tests."""

from __future__ import annotations

import json
from pathlib import Path


def page_data(path: Path) -> dict:
    """The data object embedded in a viewer page."""
    text = Path(path).read_text(encoding="utf-8")
    start = text.index('<script id="aerospline-data" type="application/json">')
    start = text.index(">", start) + 1
    return json.loads(text[start:text.index("</script>", start)])
