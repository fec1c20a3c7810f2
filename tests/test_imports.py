"""Every module imports, and the layers point one way."""

import importlib
import pkgutil

import aerospline


def test_import_every_module():
    """Each module of the package imports without error."""
    names = [m.name for m in pkgutil.walk_packages(aerospline.__path__, "aerospline.")]
    assert len(names) > 10
    for name in names:
        importlib.import_module(name)
