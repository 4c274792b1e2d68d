"""Robot meshes for the viewer, simplified so that a humanoid's replay stays small.

A replay embeds every mesh it draws. The G1's STL files weigh 14.5 MB (290 000 triangles, each
storing its three vertices and a normal), TALOS's 5.1 MB sent for 52 visual objects; as STL in a
base64 page they would make a 10 s replay 20–30 MB. :func:`simplified_mesh` reads an STL and
merges its vertices on a grid of ``cell`` metres (vertex clustering: each occupied cell becomes
one vertex at the mean of its points, triangles whose corners fall into fewer than three cells
disappear), then stores the mesh indexed (float32 positions and normals, uint32 faces). At the
default 3 mm the G1 keeps 117 000 triangles in 2.7 MB and TALOS 143 000 in 3.5 MB, with no
visible change at the distance a whole humanoid is viewed from.

Other mesh formats (DAE, OBJ) and primitive shapes go through pinocchio's meshcat loader as
before.
"""

from __future__ import annotations

import functools
import struct
from pathlib import Path
from typing import Any

import meshcat.geometry as mg
import numpy as np
from numpy.typing import NDArray

__all__ = ["MESH_RESOLUTION", "IndexedMesh", "read_stl", "simplified_mesh"]

#: Default vertex-clustering cell of robot meshes in a scene [m].
MESH_RESOLUTION = 0.003


def read_stl(path: str | Path) -> NDArray[np.float64]:
    """Triangle corners of an STL file (binary or ASCII) [file units], shape (3 T, 3)."""
    data = Path(path).read_bytes()
    if len(data) >= 84:
        (n,) = struct.unpack("<I", data[80:84])
        if len(data) == 84 + 50 * n:  # binary: the size is exact
            rec = np.frombuffer(
                data, dtype=np.dtype([("n", "<3f4"), ("v", "<9f4"), ("a", "<u2")]), count=n,
                offset=84,
            )  # fmt: skip
            return rec["v"].reshape(-1, 3).astype(np.float64)
    text = data.decode("ascii", errors="replace")
    rows = [line.split()[1:4] for line in text.splitlines() if line.strip().startswith("vertex")]
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


@functools.lru_cache(maxsize=256)
def simplified_mesh(
    path: str, cell: float
) -> tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.float32]]:
    """Vertex-clustered indexed mesh of an STL file (module docstring).

    Args:
        path: STL file.
        cell: grid cell [file units, m for every bundled robot] (> 0).

    Returns:
        (vertices (n, 3) float32, faces (m, 3) uint32, vertex normals (n, 3) float32, unit,
        area-weighted over the faces around each vertex).
    """
    corners = read_stl(path)
    key = np.floor(corners / cell).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    count = np.bincount(inverse, minlength=len(first)).astype(np.float64)
    vertices = np.zeros((len(first), 3))
    np.add.at(vertices, inverse, corners)
    vertices /= count[:, None]
    faces = inverse.reshape(-1, 3)
    keep = (
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    )
    faces = faces[keep]
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    face_normals = np.cross(b - a, c - a)  # length = twice the area: area weighting
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(norm > 0.0, normals / np.where(norm > 0.0, norm, 1.0), [0.0, 0.0, 1.0])
    return vertices.astype(np.float32), faces.astype(np.uint32), normals.astype(np.float32)


class IndexedMesh(mg.Geometry):
    """A three.js indexed ``BufferGeometry`` with positions and vertex normals."""

    def __init__(
        self, vertices: NDArray[np.float32], faces: NDArray[np.uint32], normals: NDArray[np.float32]
    ) -> None:
        super().__init__()
        self.vertices = vertices
        self.faces = faces
        self.normals = normals

    def lower(self, object_data: Any) -> dict[str, Any]:
        """Serialise for meshcat (float32 / uint32 arrays as msgpack extensions)."""
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {
                "attributes": {
                    "position": mg.pack_numpy_array(self.vertices.T),
                    "normal": mg.pack_numpy_array(self.normals.T),
                },
                "index": mg.pack_numpy_array(self.faces.T),
            },
        }
