"""Generated code for the symbolic model, compiled by numba and cached on disk.

Each generated module holds functions vectorised over samples: coordinates arrive as
(N, 9) arrays, the robot's numbers as the flat ``parameters.parameter_vector``.  Each
function is a thin numpy wrapper around a numba kernel that loops over the samples in
scalar code (sympy's common subexpressions, one sample at a time): the expressions have
hundreds of small terms, and as whole-array numpy operations on a few hundred samples
each term would cost a call's overhead.  The cache file name carries a hash of the
derivation source, this generator, sympy and the method, so a change to either
regenerates it; the robot's numbers never enter it.  The ``evaluation_<method>`` module is
not derived: its one kernel is those of contact kinematics, link kinematics and inverse
dynamics put together (``EVALUATION_PARTS``), for the dynamics to run one pass, not three.
Files are written to a temporary name and renamed atomically, so racing processes are
safe; numba keeps its compiled kernels beside them (``__pycache__``).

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
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from heeltoe_ros.atomic_file import write_atomically

from .parameters import METHODS, Method

if TYPE_CHECKING:
    import sympy as sp

    from .derivation import EquationsOfMotion, Kinematics, PlainSymbols

CACHE_ENV_VAR = "HEELTOE_CACHE_DIR"
_SOURCES = ("derivation.py", "codegen.py", "parameters.py")
GENERATED_MODULES: tuple[str, ...] = ("kinematics", *(f"dynamics_{method}" for method in METHODS),
                                      *(f"evaluation_{method}" for method in METHODS))
"""The name of every module ``load_generated`` generates: the derived kinematics, each method's
derived dynamics and each method's fused ``evaluation_<method>`` (``EVALUATION_PARTS``)."""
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
    """Import the generated module ``module_name`` (one of ``GENERATED_MODULES``), generating it
    first when the cache lacks it (or it fails its hash)."""
    cached = _loaded.get((module_name, os.environ.get(CACHE_ENV_VAR)))
    if cached is not None:  # the fast path of every dynamics call: no path built, no file touched
        return cached
    if module_name not in GENERATED_MODULES:
        raise ValueError(f"unknown generated module {module_name!r} (one of {', '.join(GENERATED_MODULES)})")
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
    if module_name.startswith("evaluation_"):
        functions = _evaluation_functions(module_name.removeprefix("evaluation_"))
    else:
        from . import derivation

        symbols = derivation.plain_symbols()
        if module_name == "kinematics":
            functions = _kinematics_functions(derivation.derive_kinematics(symbols), symbols)
        else:  # dynamics_<method>, the rest of GENERATED_MODULES
            method = module_name.removeprefix("dynamics_")
            functions = _dynamics_functions(derivation.derive_equations(Method(method), symbols), symbols)
    header = [
        f'"""Generated by heeltoe_dynamics.codegen ({module_name}); do not edit."""',
        "import math",
        "",
        "import numba",
        "import numpy",
        "",
    ]
    return "\n".join(header + functions) + "\n"


EVALUATION_PARTS = (
    ("contact", "kinematics", "contact_kinematics", ("position", "jacobian", "pitch", "pitch_jacobian")),
    ("link", "kinematics", "link_kinematics", ("com", "com_acceleration", "pitch", "pitch_acceleration")),
    ("dynamics", "dynamics_{method}", "inverse_dynamics", ("Q",)),
)
"""What ``motion_terms`` of module ``evaluation_<method>`` computes: (prefix of its outputs,
module, function, the function's outputs kept; ``contact_kinematics``' jdot_qd is left out)."""


def _evaluation_functions(method: str) -> list[str]:
    """``motion_terms(q, qd, qdd, p)``: the kept outputs of every ``EVALUATION_PARTS`` function in
    one loop over the samples, each named ``<prefix>_<output>``, in that order.

    Its kernel is the parts' generated kernels put together line for line (their temporaries
    renamed apart, the ones only a left-out output needs dropped), not derived again: every
    output is the same expression evaluated in the same order, so the same number, and the
    compiler computes once what the parts share (the angles' sines and cosines).  No sympy
    runs for it; it is rebuilt whenever the parts' modules are (same derivation key).
    """
    parts = [(prefix, _generated_kernel(_verified_module_source(module.format(method=method)), function), kept)
             for prefix, module, function, kept in EVALUATION_PARTS]
    inputs = ["q", "qd", "qdd"]
    parameters = parts[0][1].parameters
    if any(kernel.parameters != parameters or not set(kernel.inputs) <= set(inputs) for _, kernel, _ in parts):
        raise ValueError("the generated parts of motion_terms disagree on their parameters or inputs")
    outputs = [(f"{prefix}_{name}", kernel.shapes[name]) for prefix, kernel, kept in parts for name in kept]
    output_names = ", ".join(name for name, _ in outputs)
    lines = ["@numba.njit(cache=True)", f"def _motion_terms_kernel({', '.join(inputs)}, p, {output_names}):"]
    lines += parameters
    lines.append("    for i in range(q.shape[0]):")
    loads = dict.fromkeys(line for _, kernel, _ in parts for line in kernel.loads)  # each input read once
    lines += loads
    for prefix, kernel, kept in parts:
        lines += kernel.body(prefix, kept)
    lines += ["", "", "def motion_terms(q, qd, qdd, p):"]
    lines.append(f'    """Generated: {output_names} over N samples."""')
    for argument in inputs:
        lines.append(f"    {argument} = numpy.ascontiguousarray({argument}, dtype=numpy.float64)")
    lines.append("    n = q.shape[0]")
    for name, shape in outputs:
        lines.append(f"    {name} = numpy.zeros((n,) + {shape})")
    lines.append(f"    _motion_terms_kernel({', '.join(inputs)}, numpy.ascontiguousarray(p, dtype=numpy.float64), "
                 f"{output_names})")
    lines.append(f"    return {output_names}")
    return ["\n".join(lines) + "\n"]


def _verified_module_source(module_name: str) -> str:
    """The source of generated module ``module_name`` as loaded, generated first if need be."""
    load_generated(module_name)
    source = _verified_source(generated_module_path(module_name))
    if source is None:
        raise CodeCacheError(f"the generated module {module_name} changed while it was read")
    return source.decode()


_TEMPORARY = re.compile(r"\bt(\d+)\b")


@dataclass(frozen=True)
class _GeneratedKernel:
    """One kernel as ``_function`` writes it: its ``inputs``, its parameter lines, the lines
    reading the inputs of sample i, its temporaries (name, expression) in order, its output
    assignments (array, subscript, expression) and the per-sample shape of each output."""

    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    loads: tuple[str, ...]
    temporaries: tuple[tuple[str, str], ...]
    assignments: tuple[tuple[str, str, str], ...]
    shapes: dict[str, str]

    def body(self, prefix: str, kept: tuple[str, ...]) -> list[str]:
        """The temporaries and assignments of the ``kept`` outputs, the temporaries renamed
        ``<prefix>_t<k>`` and the outputs ``<prefix>_<output>``; temporaries they do not need dropped."""
        assignments = [(array, subscript, expression) for array, subscript, expression in self.assignments
                       if array in kept]
        needed = {name for _, _, expression in assignments for name in _TEMPORARY.findall(expression)}
        temporaries = []
        for name, expression in reversed(self.temporaries):
            if name.removeprefix("t") in needed:
                temporaries.append((name, expression))
                needed.update(_TEMPORARY.findall(expression))

        def rename(text: str) -> str:
            return _TEMPORARY.sub(rf"{prefix}_t\1", text)

        return ([f"        {rename(name)} = {rename(expression)}" for name, expression in reversed(temporaries)]
                + [f"        {prefix}_{array}[i, {subscript}] = {rename(expression)}"
                   for array, subscript, expression in assignments])


def _generated_kernel(source: str, name: str) -> _GeneratedKernel:
    """Read back function ``name``'s kernel and output shapes from a generated module's source
    (the lines ``_function`` writes); ValueError if they are not laid out that way."""
    match = re.search(rf"^def _{name}_kernel\((.*?), p, (.*?)\):\n(.*?)\n\n\ndef {name}\(.*?\n(.*?)\n    return ",
                      source, re.M | re.S)
    if match is None:
        raise ValueError(f"no generated kernel {name} in the module")
    inputs = tuple(match.group(1).split(", "))
    parameters, loads, temporaries, assignments = [], [], [], []
    for line in match.group(3).splitlines():
        if re.fullmatch(r"    \w+ = p\[\d+\]", line):
            parameters.append(line)
        elif line == f"    for i in range({inputs[0]}.shape[0]):":
            continue
        elif (load := re.fullmatch(r"        \w+ = (\w+)\[i, \d+\]", line)) and load.group(1) in inputs:
            loads.append(line)
        elif temporary := re.fullmatch(r"        (t\d+) = (.+)", line):
            temporaries.append((temporary.group(1), temporary.group(2)))
        elif assignment := re.fullmatch(r"        (\w+)\[i, ([\d, ]+)\] = (.+)", line):
            assignments.append((assignment.group(1), assignment.group(2), assignment.group(3)))
        else:
            raise ValueError(f"unexpected line in generated kernel {name}: {line!r}")
    shapes = dict(re.findall(r"^    (\w+) = numpy\.zeros\(\(n,\) \+ (\(.*\))\)$", match.group(4), re.M))
    if set(shapes) != set(match.group(2).split(", ")):
        raise ValueError(f"the outputs of generated kernel {name} have no shapes")
    return _GeneratedKernel(inputs, tuple(parameters), tuple(loads), tuple(temporaries), tuple(assignments), shapes)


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
