"""Every public function and class documents its parameters and what it returns.

numpydoc's own validator (``numpydoc.validate``) over the public API: the names in
the ``__all__`` of each module of :data:`MODULES`, and every public method and
property of the classes among them.  The checks that matter to a reader:

- GL08: there is a docstring;
- SS01: it opens with a summary line;
- PR01 / PR02: every parameter is documented (a dataclass's fields may be documented
  as its Attributes), and no parameter that does not exist;
- RT01: a function that returns something has a Returns section.

Inherited members are checked where they are defined.
"""

import importlib
import inspect

import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate")

MODULES = ("granlp", "granlp.observables", "granlp.lp", "granlp.ensemble", "granlp.compare", "granlp.plotting",
           "granlp.figures")
CHECKS = {"GL08", "SS01", "PR01", "PR02", "RT01"}


def _members(cls):
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if inspect.isfunction(value) or isinstance(value, (classmethod, staticmethod, property)):
            yield name


def public_api():
    """Import paths of every public function, class, method and property."""
    seen, paths = set(), []
    for modname in MODULES:
        mod = importlib.import_module(modname)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)) or not obj.__module__.startswith("granlp"):
                continue
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            paths.append(f"{modname}.{name}")
            if inspect.isclass(obj):
                paths += [f"{modname}.{name}.{m}" for m in _members(obj)]
    return paths


API = public_api()


def _documented_attributes(path):
    """Names in the Attributes section of a class's docstring (a dataclass documents
    its fields, which are its constructor's parameters, there)."""
    from numpydoc.docscrape import ClassDoc

    obj = numpydoc_validate.Validator._load_obj(path)
    if not inspect.isclass(obj):
        return set()
    names = set()
    for item in ClassDoc(obj)["Attributes"]:
        names.update(n.strip() for n in item.name.split(","))
    return names


def _errors(path):
    result = numpydoc_validate.validate(path)
    errors = []
    for code, msg in result["errors"]:
        if code not in CHECKS:
            continue
        if code == "PR01":
            missing = set(msg[msg.index("{") + 1:msg.rindex("}")].replace("'", "").split(", "))
            missing = {m for m in missing if not m.startswith("_")}  # private test hooks
            if missing <= _documented_attributes(path):
                continue
        errors.append(f"{code}: {msg}")
    return errors


@pytest.mark.parametrize("path", API)
def test_numpydoc(path):
    errors = _errors(path)
    assert not errors, f"{path}: " + "; ".join(errors)


def test_the_api_is_covered():
    assert "granlp.Networks.stress" in API and "granlp.observables.ChargeDistribution.sigma_f" in API
    assert "granlp.compare.compare" in API and "granlp.LinearProgram.bead_range" in API
    assert len(API) > 200


def _doc(path):
    obj = numpydoc_validate.Validator._load_obj(path)
    if isinstance(obj, property):
        obj = obj.fget
    return inspect.getdoc(obj) or ""


def test_shared_entries_are_filled_in():
    """No public docstring still holds a ``%(name)s`` placeholder of granlp._docstrings."""
    left = [path for path in API if "%(" in _doc(path)]
    assert not left, left


def test_shared_entries_are_used_and_filled():
    """Every shared entry appears in some docstring, and a placeholder names an entry."""
    import pathlib

    from granlp import _docstrings

    root = pathlib.Path(_docstrings.__file__).parent
    source = "\n".join(p.read_text() for p in root.rglob("*.py"))
    for name in _docstrings.ENTRIES:
        assert f"%({name})s" in source, f"entry {name} is never used"

    def f():
        """Summary.

        %(no_such_entry)s
        """

    with pytest.raises(KeyError):
        _docstrings.fill_doc(f)

    def g():
        """Summary.

        %(seed_parameters)s
        """

    text = _docstrings.fill_doc(g).__doc__
    assert "        Parameters\n        ----------\n        seed : int" in text and "%(" not in text
