"""``step`` and ``iges`` surfaces: one face of a CAD file, with its trimming loops.

.. code-block:: toml

    [surface]
    kind = "step"            # or "iges"
    file = "part.step"
    face = 0                 # 0-based index, or the face's name in the file

The face's surface becomes a B-spline/NURBS surface (exactly the poles,
weights, knots and degrees stored in the file; other surface types are
converted by OpenCascade) and its wires become the job's region in (u, v) —
the outer wire and one hole per inner wire — so ``[region]`` can be omitted.
The surface normal (the tool side) is the face's normal as stored, i.e. the
outward normal of a solid; ``flip_normal = true`` reverses it.

OpenCascade comes from the optional extra ``cad`` (``pip install
'csfc[cad]'``, the ``cadquery-ocp`` wheel). This module imports it only when a
job loads such a surface, so listing the plugins never needs it. Lengths are
converted to millimetres by OpenCascade's reader, whatever unit the file uses.

Not supported: a trimming loop that crosses the seam of a periodic surface
(e.g. a full cylinder face stored with its seam inside the face) is rejected by
the region check as leaving the parametric domain.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, ClassVar

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.interfaces import LoadContext, SurfaceLoader
from csfc_core.contracts.schema import BOOLEAN, NUMBER, PATH, REQUIRED, Option, Schema, ValueType

from .bspline import shown_name


def _import_occ_faces(kind: str, context: LoadContext):
    """The OpenCascade half of this plugin, or a one-line error naming the extra to install."""
    field = f"{context.section}.kind" if context.section else "kind"
    try:
        importlib.import_module("OCP")
        importlib.import_module("OCP.collections")  # new in OpenCascade 8 (cadquery-ocp 8)
    except ModuleNotFoundError as exc:
        if exc.name == "OCP":
            raise InputError(f"{kind!r} needs the optional extra: pip install 'csfc[cad]'",
                             source=context.source, field=field) from None
        raise InputError(f"{kind!r} needs OpenCascade 8 (cadquery-ocp >= 8; module {exc.name} is missing): "
                         "pip install -U 'csfc[cad]'", source=context.source, field=field) from None
    except ImportError as exc:  # OCP is there but a system library it needs is not (libGL, libX11)
        raise InputError(f"{kind!r} needs OpenCascade (pip install 'csfc[cad]'), which is installed but "
                         f"cannot be imported: {exc}", source=context.source, field=field) from None
    return importlib.import_module("csfc_surfaces._occ_faces")


class _FaceSelector(ValueType):
    """A face index (integer >= 0) or a face name (string)."""

    name = "integer or string"

    def convert(self, value):
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            raise ValueError(f"must be a face index (integer >= 0) or a face name, got {value!r}")
        if isinstance(value, int) and value < 0:
            raise ValueError(f"must be a face index >= 0, got {value}")
        if isinstance(value, str) and not value.strip():
            raise ValueError("must be a face name, got an empty string")
        return value


class _CadSurfaceLoader(SurfaceLoader):
    """Common loader of STEP and IGES faces."""

    format: ClassVar[str]
    options: ClassVar[Schema] = Schema(
        [
            Option("file", PATH, "The CAD file (relative to the job file).", default=REQUIRED),
            Option("face", _FaceSelector(), "Which face: its 0-based index in the file, or its name.", default=0),
            Option("flip_normal", BOOLEAN, "Reverse the surface normal (tool side); by default it is the face's "
                   "normal as stored (outward on a solid).", default=False),
            Option("trim_tolerance", NUMBER, "Largest distance on the surface between a trimming edge and the "
                   "polygon that samples it in (u, v).", default=0.001, unit="mm", gt=0),
        ]
    )

    def load(self, options: dict[str, Any], context: LoadContext) -> Surface:
        # Validated options carry None for keys not given: drop them before checking again.
        table = {k: val for k, val in options.items() if k != "kind" and val is not None}
        o = self.options.validate(table, source=context.source, section=context.section, base_dir=context.base_dir)

        def where(key: str) -> str:
            return f"{context.section}.{key}" if context.section else key

        occ_faces = _import_occ_faces(self.name, context)
        shown = shown_name(o["file"], context.base_dir)
        if not Path(o["file"]).is_file():
            raise InputError(f"file not found: {shown}", source=context.source, field=where("file"))
        cad = occ_faces.load_face(o["file"], self.format, o["face"], tolerance=o["trim_tolerance"],
                                  flip_normal=o["flip_normal"], shown=shown, source=context.source,
                                  field=where("face"))
        # What was read, for reports and messages.
        cad.surface.cad_face = {"file": shown, "face": cad.index, "name": cad.name,
                                "faces_in_file": cad.faces_in_file, "reversed_face": cad.reversed}
        return cad.surface


class StepSurfaceLoader(_CadSurfaceLoader):
    """The ``step`` surface kind."""

    name: ClassVar[str] = "step"
    description: ClassVar[str] = "Face of a STEP file (B-spline via OpenCascade) with its trimming loops; extra 'cad'"
    format: ClassVar[str] = "step"


class IgesSurfaceLoader(_CadSurfaceLoader):
    """The ``iges`` surface kind."""

    name: ClassVar[str] = "iges"
    description: ClassVar[str] = "Face of an IGES file (B-spline via OpenCascade) with its trimming loops; extra 'cad'"
    format: ClassVar[str] = "iges"
