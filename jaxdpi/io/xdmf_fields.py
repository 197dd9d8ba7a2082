"""XDMF sidecar so ParaView opens a series of :mod:`hdf5_fields` snapshots.

One temporal collection of uniform grids (``3DCoRectMesh``: origin and
spacing), cell-centred attributes pointing into the HDF5 files. Written
atomically (temporary file + rename) and rewritten after every snapshot.
"""

from __future__ import annotations

from jaxdpi.io.atomic import atomic_write_text


def _grid_xml(time, h5_name, shape, spacing, origin, fields):
    nx, ny, nz = shape
    lines = [
        f'      <Grid Name="t={time:.6e}" GridType="Uniform">',
        f'        <Time Value="{time:.9e}"/>',
        f'        <Topology TopologyType="3DCoRectMesh" Dimensions="{nz + 1} {ny + 1} {nx + 1}"/>',
        '        <Geometry GeometryType="ORIGIN_DXDYDZ">',
        '          <DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">'
        f"{origin[2]:.9e} {origin[1]:.9e} {origin[0]:.9e}</DataItem>",
        '          <DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">'
        f"{spacing:.9e} {spacing:.9e} {spacing:.9e}</DataItem>",
        "        </Geometry>",
    ]
    for name, ncomp in fields.items():
        kind = "Vector" if ncomp == 3 else "Scalar"
        dims = f"{nz} {ny} {nx}" + (" 3" if ncomp == 3 else "")
        lines += [
            f'        <Attribute Name="{name}" AttributeType="{kind}" Center="Cell">',
            f'          <DataItem Dimensions="{dims}" NumberType="Float" Precision="8" '
            f'Format="HDF">{h5_name}:/{name}</DataItem>',
            "        </Attribute>",
        ]
    lines.append("      </Grid>")
    return lines


def write_xdmf(path, snapshots, *, shape, spacing, origin, fields: dict) -> None:
    """Write the sidecar.

    Args:
      path: the .xdmf file; snapshots: list of ``(time [s], h5 file name
      relative to the .xdmf)``; shape: (nx, ny, nz); spacing [m]; origin [m];
      fields: name → number of components (1 or 3).
    """
    body = [
        '<?xml version="1.0" ?>',
        '<Xdmf Version="3.0">',
        "  <Domain>",
        '    <Grid Name="gas" GridType="Collection" CollectionType="Temporal">',
    ]
    for time, h5_name in snapshots:
        body += _grid_xml(time, h5_name, shape, spacing, origin, fields)
    body += ["    </Grid>", "  </Domain>", "</Xdmf>", ""]
    atomic_write_text(path, "\n".join(body))
