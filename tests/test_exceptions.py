"""Every exception the project defines survives pickling (a process pool sends them back).

The exceptions are found by importing every module of the four packages, so a new one cannot
be left out; each is built from its constructor's own parameters.
"""

import importlib
import inspect
import pickle
import pkgutil
from pathlib import Path

import pytest

PACKAGES = ("recon", "grasp", "rig", "workbench")
_SAMPLES = {"path": Path("/data/b0001/c1.png"), "key": "bonds[0].images.C1", "code": 142,
            "channel": 3}  # fmt: skip


def _project_exceptions():
    found = {}
    for name in PACKAGES:
        package = importlib.import_module(name)
        modules = [package] + [
            importlib.import_module(info.name)
            for info in pkgutil.walk_packages(package.__path__, f"{name}.")
            if not info.name.endswith("__main__")
        ]
        for module in modules:
            for _, obj in inspect.getmembers(module, inspect.isclass):
                if issubclass(obj, BaseException) and obj.__module__.split(".")[0] in PACKAGES:
                    found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return found


EXCEPTIONS = _project_exceptions()


def _build(cls):
    """An instance made through the class's own signature, with a sample for each parameter."""
    args, kwargs = [], {}
    for p in list(inspect.signature(cls.__init__).parameters.values())[1:]:
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            args.append("what went wrong")
            continue
        value = _SAMPLES.get(p.name, "what went wrong")
        if p.kind == p.KEYWORD_ONLY:
            kwargs[p.name] = value
        else:
            args.append(value)
    return cls(*args, **kwargs)


def test_the_walk_finds_the_known_exceptions():
    names = {cls.__name__ for cls in EXCEPTIONS.values()}
    assert {"InputError", "FormatError", "ImageError", "OutputError", "DegenerateError",
            "RigConfigError", "DeviceError", "EndStopError", "CameraError"} <= names  # fmt: skip


@pytest.mark.parametrize("name", sorted(EXCEPTIONS))
def test_exception_round_trips_through_pickle(name):
    original = _build(EXCEPTIONS[name])
    copy = pickle.loads(pickle.dumps(original))
    assert type(copy) is type(original)
    assert str(copy) == str(original)
    assert copy.args == original.args
    assert vars(copy) == vars(original)
