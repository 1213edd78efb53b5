"""Named records for every packed vector (issue #24): each is declared once (``layout.Layout``),
its offsets are generated from the declaration, and nothing outside the declarations indexes a
packed vector by a hand-counted number."""

from __future__ import annotations

import ast
import importlib
import pkgutil
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from numba import njit

import blfquad
from blfquad import layout as L

ROOT = Path(blfquad.__file__).parent

#: names a packed vector goes by in the package (the engine's signatures: state, measurement,
#: reference, command, error, a law's parameters and memory, a sensor's state and noise row, the
#: world), and the recorded arrays of a result (``res.x``, ``result.u``, ...)
PACKED_NAMES = {"x", "y", "r", "u", "e", "cp", "mem", "pp", "ap", "sp", "wp", "rp", "nz",
                "r2", "rm", "x0", "r0", "ref", "xs", "state"}

#: ``(file name, subscript as written)`` that look like a hand-counted offset and are not one,
#: each with its reason.  Keyed by the file's name, not its folder, so a module that moves keeps
#: its entries.
ALLOWED = {
    ("robust.py", "sp[:, :1]"): "first column of a (N, 2) table of a schedule (not its params)",
    ("cbf.py", "res.x[:3]"): "the OSQP solution: accelerations then the three slacks",
    ("simulate.py", "r[2]"): "the maximum of a (name, slice, maximum) row, a tuple",
    ("rotors.py", "r[:, 1]"): "y coordinates of the (4, 3) rotor positions",
    ("design.py", "r[:, 1]"): "y coordinates of the (4, 3) rotor positions",
    ("design.py", "r[:, 2]"): "z coordinates of the (4, 3) rotor positions",
    ("design.py", "law[1:1 + nf]"): "rows of the design model's law matrix (command, nf filter "
                                    "rows, errors), stacked in the lines above",
    ("design.py", "law[1 + nf:]"): "the error rows of the same law matrix",
}


def _lit(node) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int


def _base(node) -> str | None:
    v = node.value
    return v.id if isinstance(v, ast.Name) else (v.attr if isinstance(v, ast.Attribute) else None)


def _lit_plus(node) -> bool:
    """``6 + i``: a literal base plus an index (``off + 1``, a component of a named field, is
    fine)."""
    return isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add) and _lit(node.left)


def _why(sub: ast.Subscript) -> str | None:
    packed = _base(sub) in PACKED_NAMES
    elts = sub.slice.elts if isinstance(sub.slice, ast.Tuple) else [sub.slice]
    for k, e in enumerate(elts):
        if isinstance(e, ast.Slice):
            for b in (e.lower, e.upper):
                if b is None:
                    continue
                if packed and _lit(b) and b.value != 0:
                    return "slice by a literal number"
                if _lit_plus(b):
                    return "slice from a literal base"
        elif _lit_plus(e):
            return "index from a literal base"
        elif packed and _lit(e) and e.value > 0 and k == len(elts) - 1:
            return "index by a literal number"
    return None


def literal_offsets():
    """``(file, line, subscript, why)`` of every hand-counted offset of a packed vector outside
    the declarations (``layout.py``) and the allow-list."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "layout.py" and path.parent == ROOT:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Subscript):
                why = _why(node)
                text = ast.unparse(node)
                if why and (path.name, text) not in ALLOWED:
                    out.append((str(path.relative_to(ROOT)), node.lineno, text, why))
    return out


def test_no_literal_offsets_of_packed_vectors():
    found = literal_offsets()
    assert not found, "declare the field (layout.Layout) and index by its name:\n" + "\n".join(
        f"  {f}:{n}: {t}  ({w})" for f, n, t, w in found)


def test_the_allow_list_is_still_needed():
    seen = set()
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Subscript) and _why(node):
                seen.add((path.name, ast.unparse(node)))
    assert set(ALLOWED) <= seen, sorted(set(ALLOWED) - seen)


def test_the_scan_finds_what_it_should():
    def why(src):
        return _why(ast.parse(src).body[0].value)
    assert why("y[6:10]") and why("r[6 + i]") and why("cp[13]") and why("res.u[:, 1:4]")
    assert why("block[1 + n:]")
    assert not why("y[L.QX_Q0:L.QX_Q0 + 4]") and not why("cp[_KP + i]") and not why("x.shape[0]")
    assert not why("y[0]") and not why("R[0, 2]") and not why("ts[1:]") and not why("u[-1]")


# --- the declarations ---------------------------------------------------------------------------
def _all_layouts():
    for m in pkgutil.walk_packages(blfquad.__path__, "blfquad."):
        if not m.name.endswith("__main__"):
            importlib.import_module(m.name)
    return dict(L.LAYOUTS)


LAYOUTS = _all_layouts()


def test_every_compiled_law_and_sensor_declares_its_vectors():
    for key in ("quadrotor.state", "quadrotor.reference", "quadrotor.command", "quadrotor.params",
                "rotors.allocation", "engage.params", "robust.params", "robust.memory",
                "geometric.params", "saturation.params", "saturation.memory", "blf.params",
                "blf.memory", "pid.params", "pid.memory", "manipulator.params", "world.header",
                "world.obstacle", "world.feature", "sensors.mocap", "imu.noise", "kalman.axis",
                "onboard.state", "schedules.schedule", "references.piecewise"):
        assert key in LAYOUTS, key


@pytest.mark.parametrize("key", sorted(LAYOUTS))
def test_offsets_are_contiguous_and_sum_to_n(key):
    lay = LAYOUTS[key]
    for n in ((2, 3) if lay.symbolic else (None,)):
        end = 0
        for f in lay.fields:
            assert lay.offset(f.name, n) == end, (key, f.name)
            if f.rest:
                assert f is lay.fields[-1]
                break
            size = lay.size(f.name, n)
            assert size >= 0 and lay.slice(f.name, n) == slice(end, end + size)
            end += size
        assert end == (lay.size_at(n) if lay.symbolic else lay.n)
        assert len({f.name for f in lay.fields}) == len(lay.fields)


def test_existing_constants_keep_their_values():
    from blfquad.controllers import blf, geometric, pid, robust, saturation
    from blfquad.estimation import kalman, onboard
    from blfquad.models import manipulator
    from blfquad.references import schedules
    from blfquad.scenarios import world
    from blfquad.sensors import imu
    from blfquad.sensors import state as sensors
    assert (L.QX_N, L.QY_N, L.QR_N, L.QU_N, L.QE_N) == (17, 13, 18, 4, 6)
    # QP_N 60 -> 73 and QA_N 35 -> 37: the identified models' options, appended (issue #25)
    # QP_N 73 -> 77: the turbulence table's header, appended (issue #26)
    assert L.QP_N == 81 and L.QA_N == 37 and L.SAT_N == 4 and L.QG_N == 34 and L.QG_OFFSET_N == 17
    assert (L.QP_I0, L.QP_IINV0, L.QP_RP0, L.QP_RD0, L.QP_WIND0, L.QP_F0, L.QP_T0, L.QP_COM0,
            L.QP_EFF0) == (4, 13, 31, 43, 47, 50, 53, 1, 56)
    assert L.QX_QUAT == slice(6, 10) and L.QR_YAW_ACC == 17 and L.QA_MODE == 34
    assert (robust._L1P, robust._L2P, robust._L1Q, robust._L2Q) == (13, 16, 19, 22)
    assert (robust._INNER, robust._FSCHP, robust._DI) == (42, 54, 54 + 2 * schedules.SCHEDULE_SIZE)
    # _NMEM 24 -> 29 and _NP 194 -> 197: the filter's Φ cache and the derived δI, appended (#29)
    assert (robust._M_F, robust._M_KMAX, robust._M_PHI, robust._NMEM) == (2, 18, 25, 29)
    assert (geometric._KX, geometric._KV, geometric._KR, geometric._KW, geometric._M,
            geometric._J, geometric._G, geometric._NP) == (0, 3, 6, 9, 12, 13, 22, 23)
    assert (saturation._A_AP, saturation._A_N, saturation._M_DELTA, saturation._M_N) == (
        21, 21 + L.QA_N, 8, 11)
    assert (blf.BP_N, blf.BP_HEAD, pid.PM_HEAD) == (0, 1, 2)
    assert (manipulator.el_model_offset(2), manipulator.el_scratch_size(2)) == (7, 12)
    assert (world._WP_BOX, world._WP_HEAD, world._OB_ENDS, world._OB_N, world._FT_N) == (
        8, 16, 12, 16, 12)
    assert (sensors._MC_FIFO, sensors._QS_DROP, imu.IMU_NOISE, kalman.KF_N) == (24, 14, 12, 27)
    assert (onboard._FIFO, onboard.N_NOISE, schedules.SCHEDULE_SIZE) == (59, 18, 70)
    assert (robust._DI, robust._NP) == (194, 197)


def test_dof_offsets_in_compiled_code():
    c = L.LAYOUTS["blf.memory"].coefficients("acc")

    @njit
    def at(n):
        return L.dof_offset(c, n)

    assert [at(n) for n in (1, 2, 3)] == [L.LAYOUTS["blf.memory"].offset("acc", n)
                                          for n in (1, 2, 3)] == [5, 12, 21]


def test_declaration_errors_name_the_problem():
    with pytest.raises(ValueError, match="twice"):
        L.Layout("test.twice", "", [L.Field("a"), L.Field("a")])
    with pytest.raises(ValueError, match="last"):
        L.Layout("test.rest", "", [L.Field("a", L.REST), L.Field("b")])
    with pytest.raises(KeyError, match="fields: mass"):
        L.QUAD_PARAMS.field("mas")
    with pytest.raises(TypeError, match="pass n="):
        L.LAYOUTS["blf.params"].offset("k_a")
    L.LAYOUTS.pop("test.twice", None)
    L.LAYOUTS.pop("test.rest", None)


def test_table_lists_every_field():
    text = L.QUAD_PARAMS.table()
    assert "| 4:13 | `inertia` | 3 x 3 | kg m^2 |" in text
    assert all(f"`{f.name}`" in text for f in L.QUAD_PARAMS.fields)
    assert "| 1 + n:1 + 2n | `k_a` | n |" in L.LAYOUTS["blf.params"].table()


DOCS = Path(__file__).parents[1] / "docs" / "layouts.md"
DOCS_HEAD = """# Packed vectors

Generated from the declarations (`blfquad.layout.Layout`): `tests/test_records.py` checks that
this file is current and rewrites it when it is not (commit the result).  `n` is the degrees of
freedom of an Euler–Lagrange law; "the rest" is a tail whose own layout is named in its row.

"""


def layouts_markdown() -> str:
    return DOCS_HEAD + L.tables()


def test_docs_list_every_layout():
    want = layouts_markdown()
    if not DOCS.exists() or DOCS.read_text(encoding="utf-8") != want:
        DOCS.write_text(want, encoding="utf-8")  # regenerated: commit it
        pytest.fail(f"{DOCS} was out of date and has been regenerated; commit it")


def test_c_struct_declares_every_float():
    text = L.QUAD_PARAMS.c_struct("quad_params_t")
    assert "float inertia[3][3];  /* kg m^2; inertia about the COM" in text
    assert "sizeof(quad_params_t) == 81 * sizeof(float)" in text


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
def test_c_structs_compile(tmp_path):
    src = ["#include <stddef.h>"]
    for key, lay in sorted(LAYOUTS.items()):
        src.append(lay.c_struct(key.replace(".", "_") + "_t", n=2 if lay.symbolic else None))
    path = tmp_path / "layouts.c"
    path.write_text("\n".join(src), encoding="utf-8")
    done = subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-fsyntax-only", str(path)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_packed_vectors_match_their_declarations():
    from blfquad.controllers.blf import SymmetricBLF
    from blfquad.controllers.geometric import GeometricController
    from blfquad.controllers.robust import RSBController
    assert RSBController().params().shape == (L.LAYOUTS["robust.params"].n,)
    assert RSBController().initial_memory().shape == (L.LAYOUTS["robust.memory"].n,)
    assert GeometricController().params().shape == (L.LAYOUTS["geometric.params"].n,)
    b = SymmetricBLF(kb=0.06)
    cp = b.params()
    lay = L.LAYOUTS["blf.params"]
    assert cp[lay.offset("n")] == 2 and np.all(cp[lay.slice("k_b", 2)] == 0.06)
    assert b.initial_memory().shape == (L.LAYOUTS["blf.memory"].size_at(2),)
