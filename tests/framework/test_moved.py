"""Old import paths of bt_manip 0.1 still work for one release, with a DeprecationWarning."""

from __future__ import annotations

import importlib
import sys
import warnings

import pytest

from bt_manip._moved import MOVED_MODULES


def test_an_old_module_path_is_the_module_at_its_new_home_with_a_warning():
    sys.modules.pop("bt_manip.manifest", None)
    with pytest.warns(DeprecationWarning, match="bt_manip.manifest moved to"):
        old = importlib.import_module("bt_manip.manifest")
    assert old is importlib.import_module("bt_manip.framework.manifest")


def test_every_new_home_in_the_table_exists():
    for new in MOVED_MODULES.values():
        assert importlib.util.find_spec(new) is not None, new


def test_old_names_of_former_modules_forward_and_submodules_do_not_warn():
    with pytest.warns(DeprecationWarning, match="bt_manip.testing.fakes.make_fake_context"):
        from bt_manip.testing import make_fake_context  # noqa: F401
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from bt_manip.testing import fakes  # noqa: F401 - a submodule: no warning
    with pytest.raises(ImportError):
        from bt_manip.testing import no_such_name  # noqa: F401
