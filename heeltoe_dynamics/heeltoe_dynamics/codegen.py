"""Generated code for the symbolic model, compiled by numba and cached on disk.

Each generated module holds functions vectorised over samples: coordinates arrive as
(N, 9) arrays, the robot's numbers as the flat ``parameters.parameter_vector``.  Each
function is a thin numpy wrapper around a numba kernel that loops over the samples in
scalar code (sympy's common subexpressions, one sample at a time): the expressions have
hundreds of small terms, and as whole-array numpy operations on a few hundred samples
each term would cost a call's overhead.  The cache file name carries a hash of the
derivation source, this generator, sympy and the method, so a change to either
regenerates it; the robot's numbers never enter it.  Files are written to a temporary
name and renamed atomically, so racing processes are safe; numba keeps its compiled
kernels beside them (``__pycache__``).

Loading runs the cached code, so the cache is trusted only as far as it is private:
the cache folder (and numba's ``__pycache__`` in it) must be owned by this user and not
writable by group or others, and so must each module file, else CodeCacheError names
the folder or file and how to fix it.  Each module has a ``.sha256`` file beside it with
the hash of its content; the content is read once, its hash checked, and those very
bytes are compiled and run, so a file changed after it was written (or without its
hash) is regenerated, never imported.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from heeltoe_ros.atomic_file import write_atomically

if TYPE_CHECKING:
    import sympy as sp

    from .derivation import EquationsOfMotion, Kinematics, PlainSymbols

CACHE_ENV_VAR = "HEELTOE_CACHE_DIR"
_SOURCES = ("derivation.py", "codegen.py", "parameters.py")
_loaded: dict[tuple[str, str | None], ModuleType] = {}
"""Loaded modules by (name, $HEELTOE_CACHE_DIR): the derivation sources are read once per process."""


class CodeCacheError(RuntimeError):
    """The generated-code cache is not private to this user: its code is not loaded."""

def cache_dir() -> Path:
    """Directory of the generated modules: $HEELTOE_CACHE_DIR, default ~/.cache/heeltoe."""
    return Path(os.environ.get(CACHE_ENV_VAR) or Path.home() / ".cache" / "heeltoe")


@functools.cache
def cache_key(module_name: str) -> str:
    """Hash of the derivation code, the generator, sympy's version and the module's name (method)."""
    digest = hashlib.sha256(module_name.encode())
    digest.update(version("sympy").encode())
    for source in _SOURCES:
        digest.update(Path(__file__).with_name(source).read_bytes())
    return digest.hexdigest()[:20]


def generated_module_path(module_name: str) -> Path:
    """Where the generated module ``module_name`` lives for the current derivation code."""
    return cache_dir() / f"heeltoe_{module_name}_{cache_key(module_name)}.py"


def check_private(path: Path) -> None:
    """Raise CodeCacheError unless ``path`` is owned by this user and not writable by group or others."""
    status = path.stat()
    if status.st_uid != os.getuid():
        raise CodeCacheError(f"{path} is owned by user id {status.st_uid}, not by this user ({os.getuid()}): "
                             f"generated code is not loaded from it (set ${CACHE_ENV_VAR} to a folder of your own)")
    if status.st_mode & 0o022:
        raise CodeCacheError(f"{path} is writable by group or others (mode {status.st_mode & 0o777:o}): generated "
                             f"code is not loaded from it (chmod go-w it, or set ${CACHE_ENV_VAR})")


def _content_hash_path(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _verified_source(path: Path) -> bytes | None:
    """The module's bytes if they match the hash recorded beside them, else None (regenerate)."""
    if not path.exists():
        return None
    check_private(path)
    source = path.read_bytes()
    try:
        recorded = _content_hash_path(path).read_text().strip()
    except OSError:
        return None
    return source if hashlib.sha256(source).hexdigest() == recorded else None


def load_generated(module_name: str) -> ModuleType:
    """Import the generated module, generating it first when the cache lacks it (or it fails its hash)."""
    cached = _loaded.get((module_name, os.environ.get(CACHE_ENV_VAR)))
    if cached is not None:  # the fast path of every dynamics call: no path built, no file touched
        return cached
    path = generated_module_path(module_name)
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    check_private(path.parent)
    if (path.parent / "__pycache__").exists():
        check_private(path.parent / "__pycache__")
    source = _verified_source(path)
    if source is None:
        source = _generate_source(module_name).encode()
        _write_atomically(path, source)
        _write_atomically(_content_hash_path(path), hashlib.sha256(source).hexdigest().encode())
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None:
        raise ImportError(f"cannot make a module of the generated code {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # numba's kernel cache re-imports the module by name
    exec(compile(source, str(path), "exec"), module.__dict__)  # the verified bytes, not a re-read file
    _loaded[(module_name, os.environ.get(CACHE_ENV_VAR))] = module
    return module


def _write_atomically(path: Path, data: bytes) -> None:
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    write_atomically(path, data, mode=0o644)  # private by its folder, readable like an installed module


def _generate_source(module_name: str) -> str:
    from . import derivation
    from .parameters import Method

    symbols = derivation.plain_symbols()
    if module_name == "kinematics":
        functions = _kinematics_functions(derivation.derive_kinematics(symbols), symbols)
    elif module_name.startswith("dynamics_"):
        method = module_name.removeprefix("dynamics_")
        functions = _dynamics_functions(derivation.derive_equations(Method(method), symbols), symbols)
    else:
        raise ValueError(f"unknown generated module {module_name!r}")
    header = [
        f'"""Generated by heeltoe_dynamics.codegen ({module_name}); do not edit."""',
        "import math",
        "",
        "import numba",
        "import numpy",
        "",
    ]
    return "\n".join(header + functions) + "\n"


def _dynamics_functions(equations: EquationsOfMotion, symbols: PlainSymbols) -> list[str]:
    import sympy as sp

    q, qd, qdd = symbols.q, symbols.qd, symbols.qdd
    inverse = equations.mass_matrix * sp.Matrix(qdd) + equations.bias
    return [
        _function("mass_matrix", {"q": q}, symbols, [("M", sp.Array(equations.mass_matrix))]),
        _function("bias_forces", {"q": q, "qd": qd}, symbols, [("CG", sp.Array(equations.bias)[:, 0])]),
        _function("gravity_forces", {"q": q}, symbols, [("G", sp.Array(equations.gravity)[:, 0])]),
        _function("inverse_dynamics", {"q": q, "qd": qd, "qdd": qdd}, symbols, [("Q", sp.Array(inverse)[:, 0])]),
    ]


def _kinematics_functions(kinematics: Kinematics, symbols: PlainSymbols) -> list[str]:
    import sympy as sp

    from heeltoe_planner.robot_model import SIDES

    from .parameters import CONTACT_POINTS, LINK_NAMES

    q, qd, qdd = sp.Matrix(symbols.q), sp.Matrix(symbols.qd), sp.Matrix(symbols.qdd)

    def jacobian_terms(position: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix]:
        jacobian = position.jacobian(q)
        return jacobian, (jacobian * qd).jacobian(q) * qd

    positions, jacobians, bias = [], [], []
    for side in SIDES:
        side_terms = [jacobian_terms(kinematics.points[(side, point)]) for point in CONTACT_POINTS]
        positions.append([list(kinematics.points[(side, point)]) for point in CONTACT_POINTS])
        jacobians.append([term[0].tolist() for term in side_terms])
        bias.append([list(term[1]) for term in side_terms])
    pitch = [kinematics.foot_pitch[side] for side in SIDES]
    pitch_jacobian = [[sp.diff(angle, qi) for qi in q] for angle in pitch]

    com, com_acceleration = [], []
    for link in LINK_NAMES:
        jacobian, jdot_qd = jacobian_terms(kinematics.link_com[link])
        com.append(list(kinematics.link_com[link]))
        com_acceleration.append(list(jacobian * qdd + jdot_qd))
    link_pitch = [kinematics.link_pitch[link] for link in LINK_NAMES]
    link_pitch_acceleration = [sum(sp.diff(angle, qi) * ai for qi, ai in zip(q, qdd)) for angle in link_pitch]
    return [
        _function(
            "contact_kinematics",
            {"q": symbols.q, "qd": symbols.qd},
            symbols,
            [
                ("position", sp.Array(positions)),
                ("jacobian", sp.Array(jacobians)),
                ("jdot_qd", sp.Array(bias)),
                ("pitch", sp.Array(pitch)),
                ("pitch_jacobian", sp.Array(pitch_jacobian)),
            ],
        ),
        _function(
            "link_kinematics",
            {"q": symbols.q, "qd": symbols.qd, "qdd": symbols.qdd},
            symbols,
            [
                ("com", sp.Array(com)),
                ("com_acceleration", sp.Array(com_acceleration)),
                ("pitch", sp.Array(link_pitch)),
                ("pitch_acceleration", sp.Array(link_pitch_acceleration)),
            ],
        ),
    ]


def _function(name: str, inputs: dict[str, Sequence[sp.Symbol]], symbols: PlainSymbols,
              outputs: list[tuple[str, sp.Array]]) -> str:
    """Source of ``name(<inputs>, p)``: each input (N, 9), p the parameter vector; returns the
    named outputs (sympy arrays of any shape) as (N, *shape) float arrays.

    The work is done by ``_<name>_kernel``, compiled by numba on first use (and cached),
    which fills zero-initialised outputs sample by sample.
    """
    import sympy as sp
    from sympy.printing.pycode import PythonCodePrinter

    printer = PythonCodePrinter({"fully_qualified_modules": True, "allow_unknown_functions": False})
    flat = [sp.sympify(entry) for _, array in outputs for entry in sp.flatten(array.tolist())]
    replacements, reduced = sp.cse(flat, symbols=sp.numbered_symbols("t"), optimizations="basic")
    arguments = ", ".join(inputs)
    output_names = ", ".join(output for output, _ in outputs)
    kernel = f"_{name}_kernel"
    lines = ["@numba.njit(cache=True)", f"def {kernel}({arguments}, p, {output_names}):"]
    for index, parameter in enumerate(symbols.parameters.values()):
        lines.append(f"    {parameter} = p[{index}]")
    first = next(iter(inputs))
    lines.append(f"    for i in range({first}.shape[0]):")
    for argument, argument_symbols in inputs.items():
        for index, symbol in enumerate(argument_symbols):
            lines.append(f"        {symbol} = {argument}[i, {index}]")
    for symbol, expression in replacements:
        lines.append(f"        {symbol} = {printer.doprint(expression)}")
    position = 0
    for output_name, array in outputs:
        entries = sp.flatten(array.tolist())
        for flat_index in range(len(entries)):
            expression = reduced[position + flat_index]
            if expression != 0:
                subscript = ", ".join(str(i) for i in _unravel(flat_index, array.shape))
                lines.append(f"        {output_name}[i, {subscript}] = {printer.doprint(expression)}")
        position += len(entries)
    lines += ["", "", f"def {name}({arguments}, p):"]
    lines.append(f'    """Generated: {output_names} over N samples."""')
    for argument in inputs:
        lines.append(f"    {argument} = numpy.ascontiguousarray({argument}, dtype=numpy.float64)")
    lines.append(f"    n = {first}.shape[0]")
    for output_name, array in outputs:
        lines.append(f"    {output_name} = numpy.zeros((n,) + {tuple(array.shape)!r})")
    lines.append(f"    {kernel}({arguments}, numpy.ascontiguousarray(p, dtype=numpy.float64), {output_names})")
    lines.append(f"    return {output_names}")
    return "\n".join(lines) + "\n"


def _unravel(flat_index: int, shape: tuple[int, ...]) -> tuple[int, ...]:
    index = []
    for size in reversed(shape):
        index.append(flat_index % size)
        flat_index //= size
    return tuple(reversed(index))
