"""Small PartNet-Mobility style folders (mobility.urdf, textured_objs/*.obj, semantics.txt),
written by the tests: a cabinet with a drawer and a cabinet with a door."""

from __future__ import annotations

import pathlib

import numpy as np
import trimesh


def _box(center, size) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=size, transform=trimesh.transformations.translation_matrix(
        center))


def _write_obj(folder: pathlib.Path, name: str, *boxes: trimesh.Trimesh) -> str:
    """Several boxes as one obj (separate pieces, like a PartNet part); its relative path."""
    path = folder / "textured_objs" / f"{name}.obj"
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.util.concatenate(list(boxes)).export(path)
    return f"textured_objs/{name}.obj"


def _link(name: str, meshes: list[str], origin=(0.0, 0.0, 0.0)) -> str:
    xyz = " ".join(f"{v:g}" for v in origin)
    shapes = "".join(
        f'<{kind}><origin xyz="{xyz}"/><geometry><mesh filename="{m}"/></geometry></{kind}>'
        for m in meshes for kind in ("visual", "collision"))
    return f'  <link name="{name}">{shapes}</link>\n'


def _frame(folder: pathlib.Path) -> str:
    """A 0.4 × 0.5 × 0.3 m open-front carcass (front face at x = 0)."""
    return _write_obj(folder, "carcass",
                      _box((0.2, 0.0, 0.01), (0.4, 0.5, 0.02)), _box((0.2, 0.0, 0.29),
                                                                      (0.4, 0.5, 0.02)),
                      _box((0.2, -0.24, 0.15), (0.4, 0.02, 0.3)),
                      _box((0.2, 0.24, 0.15), (0.4, 0.02, 0.3)),
                      _box((0.39, 0.0, 0.15), (0.02, 0.5, 0.3)))


def _write_cabinet(folder: pathlib.Path, name: str, part: list[str], carcass: str, kind: str,
                   origin: str, axis: str, upper: float, semantic: str) -> pathlib.Path:
    """mobility.urdf and semantics.txt of a cabinet: link_0 (the meshes `part`) on a `kind`
    joint to link_1 (the carcass), which is fixed to the base; joint_0 starts on line 6."""
    urdf = (f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base"/>\n'
            + _link("link_0", part) + _link("link_1", [carcass]) +
            f'  <joint name="joint_0" type="{kind}">\n'
            f'    <origin xyz="{origin}"/>\n    <axis xyz="{axis}"/>\n'
            '    <child link="link_0"/>\n    <parent link="link_1"/>\n'
            f'    <limit lower="0" upper="{upper:g}"/>\n  </joint>\n'
            '  <joint name="joint_1" type="fixed">\n'
            '    <child link="link_1"/>\n    <parent link="base"/>\n  </joint>\n</robot>\n')
    (folder / "mobility.urdf").write_text(urdf)
    (folder / "semantics.txt").write_text(f"link_0 {semantic}\nlink_1 static cabinet_body\n")
    return folder


def cabinet_with_drawer(folder: pathlib.Path) -> pathlib.Path:
    """link_0: a drawer (front, box as one mesh of four pieces, bar handle) on a slider along
    -x with 0.25 m travel; link_1: the carcass."""
    folder.mkdir(parents=True, exist_ok=True)
    carcass = _frame(folder)
    front = _write_obj(folder, "drawer_front", _box((-0.01, 0.0, 0.0), (0.02, 0.44, 0.24)))
    box = _write_obj(folder, "drawer_box",
                     _box((0.18, 0.0, -0.11), (0.36, 0.42, 0.01)),
                     _box((0.18, -0.205, 0.0), (0.36, 0.01, 0.2)),
                     _box((0.18, 0.205, 0.0), (0.36, 0.01, 0.2)),
                     _box((0.355, 0.0, 0.0), (0.01, 0.42, 0.2)))
    handle = _write_obj(folder, "drawer_handle",
                        _box((-0.055, 0.0, 0.0), (0.016, 0.12, 0.016)),
                        _box((-0.035, -0.05, 0.0), (0.03, 0.012, 0.012)),
                        _box((-0.035, 0.05, 0.0), (0.03, 0.012, 0.012)))
    return _write_cabinet(folder, "cabinet_drawer", [front, box, handle], carcass,
                          "prismatic", "0 0 0.15", "-1 0 0", 0.25, "slider drawer")


def cabinet_with_door(folder: pathlib.Path) -> pathlib.Path:
    """link_0: a door hinged on its -y edge (revolute about +z, 0..1.6 rad) with a vertical
    bar handle near its free edge; link_1: the carcass. The door's meshes are given in the
    link frame, which sits on the hinge."""
    folder.mkdir(parents=True, exist_ok=True)
    carcass = _frame(folder)
    panel = _write_obj(folder, "door_panel", _box((-0.01, 0.25, 0.0), (0.02, 0.5, 0.3)))
    handle = _write_obj(folder, "door_handle",
                        _box((-0.055, 0.44, 0.0), (0.016, 0.016, 0.12)),
                        _box((-0.035, 0.44, -0.05), (0.03, 0.012, 0.012)),
                        _box((-0.035, 0.44, 0.05), (0.03, 0.012, 0.012)))
    return _write_cabinet(folder, "cabinet_door", [panel, handle], carcass, "revolute",
                          "0 -0.25 0.15", "0 0 1", 1.6, "hinge door")


def concave_piece() -> trimesh.Trimesh:
    """One closed L-shaped block 5 cm thick (a single non-convex piece): the L's outline in x-z,
    extruded along y, the fan from its inner corner triangulating each face."""
    outline = np.array([[0.02, 0.02], [0.2, 0.02], [0.2, 0.0], [0.0, 0.0], [0.0, 0.2],
                        [0.02, 0.2]])  # starts at the reflex corner, which sees every vertex
    n = len(outline)
    verts = np.array([[x, y, z] for y in (-0.025, 0.025) for x, z in outline])
    faces = [[0, i + 1, i] for i in range(1, n - 1)]  # y = -0.025
    faces += [[n, n + i, n + i + 1] for i in range(1, n - 1)]  # y = +0.025
    faces += [f for i in range(n) for f in ([i, (i + 1) % n, n + i],
                                            [(i + 1) % n, n + (i + 1) % n, n + i])]
    mesh = trimesh.Trimesh(verts, faces, process=True)
    mesh.fix_normals()
    return mesh


if __name__ == "__main__":
    import sys

    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "partnet")
    for name, make in (("drawer", cabinet_with_drawer), ("door", cabinet_with_door)):
        print(make(root / name))
