"""The plug-in contracts: every registered method and importer module against its Protocol.

``learning.registry.MethodModule`` and ``data.importers.base.Importer`` say what a module
provides; here each registered module is checked for every member and for the parameter
names of every function (test/test_mypy.py checks the types statically).
"""

import inspect
import types

from gaze_object_detector.core.errors import ModelError
from gaze_object_detector.data.importers import IMPORTERS
from gaze_object_detector.data.importers.base import Importer
from gaze_object_detector.learning import registry
from gaze_object_detector.learning.registry import method_module, MethodModule
import pytest


def contract_gaps(module, protocol):
    """Return what ``module`` lacks of ``protocol`` (members, functions' parameter names)."""
    members = set(protocol.__annotations__) | {
        k for k, v in vars(protocol).items()
        if (inspect.isfunction(v) or isinstance(v, property)) and not k.startswith('_')}
    gaps = []
    for name in sorted(members):
        if not hasattr(module, name):
            gaps.append(f'{name} missing')
            continue
        want = getattr(protocol, name, None)
        if inspect.isfunction(want):
            have = getattr(module, name)
            if not callable(have):
                gaps.append(f'{name} is not callable')
                continue
            expected = list(inspect.signature(want).parameters)[1:]   # without self
            got = list(inspect.signature(have).parameters)
            if got != expected:
                gaps.append(f'{name}{tuple(got)}, the contract has {name}{tuple(expected)}')
    return gaps


def test_every_registered_method_module_meets_the_contract():
    for name in registry.METHODS:
        module = method_module(name)
        assert isinstance(module, MethodModule), name
        assert contract_gaps(module, MethodModule) == [], name


def test_every_importer_meets_the_contract():
    assert IMPORTERS
    for name, module in IMPORTERS.items():
        assert isinstance(module, Importer), name
        assert contract_gaps(module, Importer) == [], name
        assert module.FORMAT == name


@pytest.mark.parametrize('protocol, module, drop', [
    (MethodModule, 'knn', 'export'), (MethodModule, 'tree', 'PARAMS'),
    (Importer, 'pupil-core', 'load'), (Importer, 'box-tracks', 'SUMMARY')])
def test_a_module_that_lost_a_member_fails_the_check(protocol, module, drop):
    real = method_module(module) if protocol is MethodModule else IMPORTERS[module]
    copy = types.SimpleNamespace(**{k: v for k, v in vars(real).items() if k != drop})
    assert not isinstance(copy, protocol)
    assert contract_gaps(copy, protocol) == [f'{drop} missing']


def test_a_function_with_other_parameters_fails_the_check():
    real = IMPORTERS['pupil-core']
    copy = types.SimpleNamespace(**vars(real))
    copy.load = lambda path, options: None
    assert contract_gaps(copy, Importer) == [
        "load('path', 'options'), the contract has load('source', 'options')"]


def test_method_module_refuses_a_module_without_the_contract(monkeypatch):
    monkeypatch.setitem(registry.METHODS, 'no_such', (('classifier',), 'common'))
    with pytest.raises(ModelError, match='lacks what a method module provides'):
        method_module('no_such')
