"""output.merge_xdmf_collections on the XML that each dolfinx writes: one temporal collection per
function (0.5.2 and 0.9 alike) becomes one collection of grids holding every field of a time,
each grid including the mesh through an xi:include in the standard XInclude namespace (dolfinx
0.9 spells it https://, which ParaView's reader does not know: it then finds no mesh and
crashes) and the topology spelled as the XDMF standard has it."""
import xml.etree.ElementTree as ET

import pytest

from fem_gouge import output

RAW = """<?xml version="1.0"?>
<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>
<Xdmf Version="3.0" xmlns:xi="{ns}">
  <Domain>
    <Grid Name="mesh" GridType="Uniform">
      <Topology TopologyType="PolyLine" NumberOfElements="2" NodesPerElement="2">
        <DataItem Dimensions="2 2" NumberType="Int" Format="HDF">f.h5:/Mesh/mesh/topology</DataItem>
      </Topology>
      <Geometry GeometryType="XY">
        <DataItem Dimensions="3 2" Format="HDF">f.h5:/Mesh/mesh/geometry</DataItem>
      </Geometry>
    </Grid>
{collections}
  </Domain>
</Xdmf>
"""
STEP = """      <Grid Name="{f}" GridType="Uniform">
        <xi:include xpointer="xpointer(/Xdmf/Domain/Grid[@GridType='Uniform'][1]/*[self::Topology or self::Geometry])" />
        <Time Value="{t}" />
        <Attribute Name="{f}" AttributeType="Scalar" Center="Node">
          <DataItem Dimensions="3 1" Format="HDF">f.h5:/Function/{f}/{t}</DataItem>
        </Attribute>
      </Grid>"""


@pytest.mark.parametrize("ns", ["http://www.w3.org/2001/XInclude",      # dolfinx 0.5.2
                                "https://www.w3.org/2001/XInclude"])    # dolfinx 0.9
def test_merged_index_has_one_grid_per_time_with_the_mesh_included(tmp_path, ns):
    collections = "\n".join(
        f'    <Grid Name="{f}" GridType="Collection" CollectionType="Temporal">\n'
        + "\n".join(STEP.format(f=f, t=t) for t in (0, 1)) + "\n    </Grid>"
        for f in ("chi", "a"))
    path = tmp_path / "fields.xdmf"
    path.write_text(RAW.format(ns=ns, collections=collections))
    output.merge_xdmf_collections(path)
    domain = ET.parse(path).getroot().find("Domain")
    assert domain.find("Grid/Topology").get("TopologyType") == "Polyline"
    (series,) = [g for g in domain if g.get("GridType") == "Collection"]
    steps = series.findall("Grid")
    assert [s.find("Time").get("Value") for s in steps] == ["0", "1"]
    for s in steps:
        assert [a.get("Name") for a in s.findall("Attribute")] == ["chi", "a"]
        assert s.find(f"{{{output.XINCLUDE}}}include") is not None
    assert "https://www.w3.org/2001/XInclude" not in path.read_text()
