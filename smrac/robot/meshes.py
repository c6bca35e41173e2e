"""Where a URDF's mesh file is, found only inside the URDF's folder and the arm's package folders.

A URDF names its meshes by ``filename``: ``package://NAME/path``, ``file:///path``, an absolute path or
one relative to the URDF. Whatever the form, the file is looked for only under the *allowed roots*: the
URDF's own folder and the arm's package folders (:attr:`smrac.robot.catalog.ArmSource.package_dirs`;
the Panda's ``package://example-robot-data/...`` resolve in example-robot-data's ``share`` folder). The
candidate is resolved first (symlinks and ``..`` followed, :meth:`pathlib.Path.resolve`) and must then lie
inside a resolved root (:meth:`pathlib.PurePath.is_relative_to`), be a regular file (not a FIFO, which
would block a reader, nor a device) and be at most :data:`MAX_MESH_BYTES` long. Anything else is refused
with a one-line :class:`~smrac.errors.UrdfError` (field ``mesh``), before the file is opened.

``package://NAME/path`` is looked up as ``ROOT/NAME/path`` in each package folder, then beside the URDF as
``URDF_DIR/NAME/path`` and ``URDF_DIR/path``. A ROS-style layout whose meshes sit beside the URDF's folder
(``../meshes``) is therefore not found for a URDF given by path: it is outside that folder.

Pure path logic: nothing here reads a mesh (and nothing imports viser or trimesh).
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence

from smrac.errors import UrdfError

__all__ = ["MAX_MESH_BYTES", "allowed_roots", "resolve_mesh"]

PACKAGE = "package://"
FILE = "file://"
MAX_MESH_BYTES = 256 * 1024 * 1024  # the Panda's largest visual (link0.dae) is ~5 MB; this is a reader's bound


def allowed_roots(urdf_dir: str | os.PathLike[str], package_dirs: Sequence[str | os.PathLike[str]] = ()
                  ) -> tuple[pathlib.Path, ...]:
    """The resolved folders a mesh may come from: the URDF's folder, then each package folder."""
    return tuple(pathlib.Path(folder).resolve() for folder in (urdf_dir, *package_dirs))


def resolve_mesh(filename: str, urdf_dir: str | os.PathLike[str],
                 package_dirs: Sequence[str | os.PathLike[str]] = ()) -> pathlib.Path:
    """The resolved mesh file that ``filename`` names, inside the URDF's folder or a package folder.

    Args:
        filename: a ``<mesh filename>`` as the URDF spells it.
        urdf_dir: the URDF file's folder.
        package_dirs: the arm's package folders (``package://NAME/...`` is ``FOLDER/NAME/...``).

    Raises:
        UrdfError: (field ``mesh``) the file is outside those folders, not found there, not a regular file,
            too large, or named by another scheme (``http://``...).
    """
    roots = allowed_roots(urdf_dir, package_dirs)
    urdf_root, package_roots = roots[0], roots[1:]
    if filename.startswith(PACKAGE):
        rest = filename[len(PACKAGE):]
        inside = rest.partition("/")[2]  # the path without the package's name
        candidates = [(root, root / rest) for root in package_roots] + [(urdf_root, urdf_root / rest)]
        if inside:
            candidates.append((urdf_root, urdf_root / inside))
    elif "://" in filename and not filename.startswith(FILE):
        raise UrdfError("mesh", filename, "names a scheme other than package:// or file://; only files inside "
                        "the URDF's folder and the arm's package folders are read")
    else:
        path = pathlib.PurePath(filename[len(FILE):] if filename.startswith(FILE) else filename)
        if path.is_absolute():
            candidates = [(root, pathlib.Path(path)) for root in roots]
        else:
            candidates = [(urdf_root, urdf_root / path)]
    outside = True
    for root, candidate in candidates:
        try:
            resolved = candidate.resolve()
        except (OSError, RuntimeError):  # a symlink loop, a name too long
            continue
        if not resolved.is_relative_to(root):
            continue
        outside = False
        if resolved.is_file():  # follows no further link: resolved has none left
            size = resolved.stat().st_size
            if size > MAX_MESH_BYTES:
                raise UrdfError("mesh", filename, f"is {size} bytes, more than the {MAX_MESH_BYTES} read")
            return resolved
    if outside:
        raise UrdfError("mesh", filename, "is outside the URDF's folder and the arm's package folders; "
                        "not read")
    raise UrdfError("mesh", filename, "is not a regular file in the URDF's folder or the arm's package "
                    "folders")
