"""The public API of ``pantomon_core.method`` and ``pantomon_core.io`` documented in numpydoc, and the documentation
checked against the code (python-control's docstrings test is the model).

Every public module-level function and class of those packages (the subpackage ``io.bag`` included), and every
public method and property a class defines, is validated by numpydoc's own validator (``numpydoc.validate``): a
docstring; its Parameters those of the signature, in its order, each with a type and a description (a class's
are its constructor's: a dataclass's fields); a Returns section where the code returns a value, a Yields section
for a generator; only numpydoc's sections, in numpydoc's order. Beside numpydoc's checks, two of the project's:
a function annotated to return ``X | None`` says in its Returns when it returns None, and every exception a
function raises itself (``raise Error(...)`` in its own body; a class's constructor: in the class's) is named in
its Raises. The Examples are run as doctests. The docstrings' layout (a one-line summary, sections underlined) is
ruff's pydocstyle rules' to check, with the numpy convention (pyproject.toml).
"""

from __future__ import annotations

import ast
import doctest
import enum
import importlib
import inspect
import pkgutil
import re
import textwrap
import types
import typing
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from numpydoc.docscrape import get_doc_object
from numpydoc.validate import validate

PACKAGES = ("pantomon_core.method", "pantomon_core.io")

# numpydoc's checks that the contract needs (the summary's and the layout's are ruff's; See Also, Examples and an
# extended summary are not required of every definition)
CHECKS = {
    "GL06": "a section numpydoc does not know",
    "GL07": "sections out of numpydoc's order",
    "GL08": "no docstring",
    "PR01": "a parameter not documented",
    "PR02": "a documented parameter the signature does not have",
    "PR03": "the parameters documented in another order than the signature's",
    "PR04": "a parameter without a type",
    "PR07": "a parameter without a description",
    "PR10": "a parameter without a space before its colon",
    "RT01": "no Returns section where the code returns a value",
    "RT03": "a return value without a description",
    "YD01": "no Yields section for a generator",
}


def _modules() -> list[types.ModuleType]:
    modules = []
    for root in PACKAGES:
        package = importlib.import_module(root)
        modules.append(package)
        for info in pkgutil.walk_packages(package.__path__, root + "."):
            modules.append(importlib.import_module(info.name))
    return modules


MODULES = _modules()


def _function_of(member: object) -> Callable[..., Any] | None:
    """The function behind a class member (a method, a static or class method, a property's getter), else None."""
    if isinstance(member, property):
        return member.fget
    if isinstance(member, (staticmethod, classmethod)):
        return typing.cast(Callable[..., Any], member.__func__)
    return typing.cast(Callable[..., Any], member) if inspect.isfunction(member) else None


def _public(module: types.ModuleType) -> Iterator[tuple[str, Any]]:
    """The module's public definitions, by qualified name: its functions and classes, each class's own methods and
    properties (inherited and underscored names left out)."""
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj):
            yield f"{module.__name__}.{name}", obj
        elif inspect.isclass(obj):
            yield f"{module.__name__}.{name}", obj
            for member_name, member in vars(obj).items():
                if member_name.startswith("_") or _function_of(member) is None:
                    continue
                yield f"{module.__name__}.{name}.{member_name}", getattr(obj, member_name) \
                    if not isinstance(member, property) else member


DEFINITIONS = [(name, obj) for module in MODULES for name, obj in _public(module)]


def test_the_packages_are_walked() -> None:
    names = {module.__name__ for module in MODULES}
    assert {"pantomon_core.method.analysis", "pantomon_core.io.bag.reader", "pantomon_core.io.validation"} <= names
    assert len(DEFINITIONS) > 300


def _numpydoc(obj: Any) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numpydoc warns of unknown sections: GL06 reports them
        return get_doc_object(obj)


@pytest.mark.parametrize(("name", "obj"), DEFINITIONS, ids=[name for name, _ in DEFINITIONS])
def test_numpydoc_validates(name: str, obj: Any) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        errors = validate(_numpydoc(obj))["errors"]
    checks = set(CHECKS)
    if inspect.isclass(obj) and (issubclass(obj, enum.Enum) or getattr(obj, "_is_protocol", False)):
        checks -= {"PR01", "PR02", "PR03"}  # an enumeration is called with a value to look up, a protocol not at all
    failed = [f"{code} ({CHECKS[code]}): {message}" for code, message in errors if code in checks]
    assert not failed, f"{name}:\n" + "\n".join(failed)


def _functions(definitions: list[tuple[str, Any]]) -> list[tuple[str, Callable[..., Any]]]:
    """The public functions and methods, properties' getters among them, and each class's ``__init__`` and
    ``__post_init__`` of its own (under the class's name: the class's docstring documents them)."""
    out = []
    for name, obj in definitions:
        if inspect.isclass(obj):
            out += [(name, member) for member_name, member in vars(obj).items()
                    if member_name in ("__init__", "__post_init__") and inspect.isfunction(member)
                    and member.__code__.co_filename == inspect.getsourcefile(obj)]  # not a dataclass's own
        elif (function := _function_of(obj)) is not None:
            out.append((name, function))
    return out


FUNCTIONS = _functions(DEFINITIONS)
DOCUMENTED_BY = {function: obj for name, obj in DEFINITIONS
                 for function in [_function_of(obj) if not inspect.isclass(obj) else None] if function is not None}


def _returns_optional(function: Callable[..., Any]) -> bool:
    annotation = inspect.signature(function, eval_str=False).return_annotation
    if annotation is inspect.Signature.empty:
        return False
    text = annotation if isinstance(annotation, str) else repr(annotation)
    return bool(re.search(r"\|\s*None\b|\bNone\s*\||Optional\[", text))


def _optional(functions: list[tuple[str, Callable[..., Any]]]) -> list[tuple[str, Callable[..., Any]]]:
    return [(name, function) for name, function in functions
            if not function.__name__.startswith("__") and _returns_optional(function)]


OPTIONAL = _optional(FUNCTIONS)


def test_optional_returns_are_found() -> None:
    assert len(OPTIONAL) >= 10


@pytest.mark.parametrize(("name", "function"), OPTIONAL, ids=[name for name, _ in OPTIONAL])
def test_a_none_return_is_said(name: str, function: Callable[..., Any]) -> None:
    if isinstance(DOCUMENTED_BY.get(function), property):  # a property's docstring describes its value
        said = inspect.getdoc(function) or ""
    else:
        said = " ".join(" ".join([value.type, *value.desc]) for value in _numpydoc(function)["Returns"])
    assert re.search(r"\bNone\b", said), f"{name} may return None: its Returns does not say when"


def _raised(function: Callable[..., Any]) -> set[str]:
    """The exception classes a function raises in its own body (not in functions defined inside it): the names of
    ``raise Name(...)``, ``raise Name`` and ``raise module.Name(...)`` with a capitalised name (a re-raise of a
    caught exception held in a variable is not one)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
    body = tree.body[0]
    names: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            if isinstance(child, ast.Raise) and child.exc is not None:
                target = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
                if name[:1].isupper():
                    names.add(name)
            visit(child)

    visit(body)
    return names


RAISING = [(name, function, raised) for name, function in FUNCTIONS if (raised := _raised(function))]


def test_raising_functions_are_found() -> None:
    assert len(RAISING) >= 20


@pytest.mark.parametrize(("name", "function", "raised"), RAISING, ids=[name for name, _, _ in RAISING])
def test_raised_exceptions_are_documented(name: str, function: Callable[..., Any], raised: set[str]) -> None:
    owner = dict(DEFINITIONS)[name]
    doc = _numpydoc(owner if inspect.isclass(owner) else function)
    documented = {word.split(".")[-1] for entry in doc["Raises"] for word in re.findall(r"[\w.]+",
                                                                                         f"{entry.name} {entry.type}")}
    missing = raised - documented
    assert not missing, f"{name} raises {sorted(missing)}, which its Raises section does not name"


def _doctests() -> list[doctest.DocTest]:
    finder = doctest.DocTestFinder(exclude_empty=True)
    tests = [test for module in MODULES for test in finder.find(module, module.__name__) if test.examples]
    return sorted(tests, key=lambda test: test.name)


DOCTESTS = _doctests()


def test_examples_exist() -> None:
    assert len(DOCTESTS) >= 10


@pytest.mark.parametrize("test", DOCTESTS, ids=[test.name for test in DOCTESTS])
def test_examples_run(test: doctest.DocTest) -> None:
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    output: list[str] = []
    result = runner.run(test, out=output.append)
    assert result.failed == 0, "".join(output)
