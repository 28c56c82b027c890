"""The library's errors survive pickling whole: they cross process pools (the study's, validate --bag's)."""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from mapval_ros.bag.options import BagError
from mapval_ros.errors import ConfigError, MapError, MapvalError, ParameterError
from mapval_ros.image_messages.rosimage import ImageEncodingError


def _round_trip(error: MapvalError) -> MapvalError:
    return pickle.loads(pickle.dumps(error))


def _refuse(radius: float) -> None:
    raise ParameterError("search_radius", f"must be in (0, 50] m, got {radius:g}")


def test_a_parameter_error_raised_in_a_worker_process_reaches_the_caller():
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("forkserver")) as pool:
        with pytest.raises(ParameterError, match=r"^search radius must be in \(0, 50\] m, got 80$") as caught:
            pool.submit(_refuse, 80.0).result()
    assert caught.value.worded({"search_radius": "--search-radius"}).startswith("--search-radius must")


def test_a_parameter_error_comes_back_with_its_parameter_and_requirement():
    error = ParameterError("search_radius", "must be in (0, 50] m, got 80")
    back = _round_trip(error)
    assert type(back) is ParameterError
    assert (back.parameter, back.requirement) == ("search_radius", "must be in (0, 50] m, got 80")
    assert str(back) == str(error) == "search radius must be in (0, 50] m, got 80"
    assert back.worded({"search_radius": "--search-radius"}) == "--search-radius must be in (0, 50] m, got 80"


@pytest.mark.parametrize("kind", [MapvalError, ConfigError, MapError, BagError, ImageEncodingError])
def test_an_error_naming_parameters_can_still_be_worded_with_flags_once_unpickled(kind):
    error = kind("{out} exists; use {force} to overwrite", parameters=("out", "force"))
    back = _round_trip(error)
    assert type(back) is kind
    assert (back.template, back.parameters, back.args) == (error.template, error.parameters, error.args)
    assert back.worded({"force": "--force"}) == "out exists; use --force to overwrite"


def test_every_error_class_of_the_package_pickles():
    def subclasses(kind: type[MapvalError]) -> list[type[MapvalError]]:
        return [kind] + [s for sub in kind.__subclasses__() for s in subclasses(sub)]

    kinds = subclasses(MapvalError)
    assert {ParameterError, BagError, ImageEncodingError} <= set(kinds)
    for kind in kinds:
        error = kind("search_radius", "must be positive") if kind is ParameterError else kind("it broke")
        back = _round_trip(error)
        assert (type(back), str(back), back.args) == (kind, str(error), error.args)
