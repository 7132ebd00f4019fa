import importlib
import importlib.util

import pytest

from tests.conftest import REPO

PACKAGES = ["perception", "kinematics", "planner", "sim", "sprayplan"]


@pytest.mark.parametrize("name", PACKAGES)
def test_package_is_ours(name):
    mod = importlib.import_module(name)
    assert mod.SPRAYPLAN_PACKAGE == name
    assert importlib.util.find_spec(name).origin.startswith(str(REPO))
    assert mod.__file__.startswith(str(REPO))


@pytest.mark.parametrize("name", PACKAGES)
def test_all_is_sorted_and_importable(name):
    mod = importlib.import_module(name)
    assert list(mod.__all__) == sorted(mod.__all__)
    for attr in mod.__all__:
        assert getattr(mod, attr) is not None, f"{name}.{attr}"


def test_one_exception_root():
    from sprayplan import BadInput, FrameNotFound, SprayplanError, Unreachable

    for cls in (BadInput, FrameNotFound, Unreachable):
        assert issubclass(cls, SprayplanError)
    e = FrameNotFound("tip", ["a", "b"])
    assert e.available == ("a", "b") and "a, b" in str(e)
    u = Unreachable({"position": [1, 2, 3]}, (0.5, 0.1))
    assert u.best_error == (0.5, 0.1)
    b = BadInput("scene.yaml", "negative spacing")
    assert str(b) == "scene.yaml: negative spacing"
