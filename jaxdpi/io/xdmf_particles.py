"""XDMF sidecars so ParaView opens particle frames stored in HDF5.

Frames are an (F, N, 3) position dataset plus per-particle (N,) radius and species in
one HDF5 group. The sidecar describes each frame as a Polyvertex grid in a temporal
collection whose Time is the frame's simulated time in seconds where the caller gives it
(``jaxdpi inhaler``: the output times), else the frame index (``jaxdpi microscale``,
whose frames are the end states of separate runs, named after them); in ParaView apply the Glyph filter (sphere, scale by ``radius``) to see
the particles.
"""

from __future__ import annotations

from pathlib import Path

from jaxdpi.io.atomic import atomic_write_text


def _item(h5_name, dataset, dims, number_type="Float", precision=8):
    return (
        f'<DataItem Dimensions="{dims}" NumberType="{number_type}" Precision="{precision}" '
        f'Format="HDF">{h5_name}:{dataset}</DataItem>'
    )


def write_xdmf(
    xdmf_path, h5_path, group: str, n_frames: int, n_particles: int, times=None, names=None
) -> Path:
    """Write an XDMF 3 sidecar for frames in ``h5_path`` under ``group``.

    Args:
        xdmf_path: file to write (placed next to the HDF5 file; the reference is relative).
        h5_path: the HDF5 file holding ``group/x`` (F, N, 3), ``group/radius`` (N,) m and
            ``group/species`` (N,).
        group: HDF5 group path, e.g. '/points/wall_90_N1_representative/frames'.
        n_frames, n_particles: F and N.
        times: (F,) simulated time of each frame [s]; None: the frame indices.
        names: (F,) grid names (ParaView's block names); None: frame0, frame1, ...
    """
    xdmf_path = Path(xdmf_path)
    h5_name = Path(h5_path).name
    times = list(range(n_frames)) if times is None else [float(t) for t in times]
    if len(times) != n_frames:
        raise ValueError(f"times: {len(times)} values for {n_frames} frames")
    names = [f"frame{k}" for k in range(n_frames)] if names is None else list(names)
    if len(names) != n_frames:
        raise ValueError(f"names: {len(names)} values for {n_frames} frames")
    grids = []
    for k in range(n_frames):
        hyper = (
            f'<DataItem ItemType="HyperSlab" Dimensions="{n_particles} 3" Type="HyperSlab">'
            f'<DataItem Dimensions="3 3" Format="XML">{k} 0 0 1 1 1 1 {n_particles} 3</DataItem>'
            + _item(h5_name, f"{group}/x", f"{n_frames} {n_particles} 3")
            + "</DataItem>"
        )
        grids.append(
            f'<Grid Name="{names[k]}" GridType="Uniform"><Time Value="{times[k]}"/>'
            f'<Topology TopologyType="Polyvertex" NumberOfElements="{n_particles}"/>'
            f'<Geometry GeometryType="XYZ">{hyper}</Geometry>'
            f'<Attribute Name="radius" AttributeType="Scalar" Center="Node">'
            + _item(h5_name, f"{group}/radius", str(n_particles))
            + "</Attribute>"
            '<Attribute Name="species" AttributeType="Scalar" Center="Node">'
            + _item(h5_name, f"{group}/species", str(n_particles), "Int", 4)
            + "</Attribute></Grid>"
        )
    text = (
        '<?xml version="1.0" ?>\n<Xdmf Version="3.0"><Domain>'
        '<Grid Name="frames" GridType="Collection" CollectionType="Temporal">'
        + "".join(grids)
        + "</Grid></Domain></Xdmf>\n"
    )
    atomic_write_text(xdmf_path, text)
    return xdmf_path
