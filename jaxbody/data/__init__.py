"""Data, the pipeline's first stage: body populations and the files they live in.

A :class:`BodyDataset` is N registered bodies on one topology (metres, Z up,
feet on the floor). It comes from Anny (:mod:`.synth`, the default
population), from a SPRING download (:mod:`.spring`), or from a dataset file;
meshes are read and written by :mod:`.mesh_io`, jaxbody's own files by the one
checksummed container of :mod:`.container`, and :mod:`.mesh_graph` answers the
topology questions (edges, parts, normals, floor placement) every later stage asks.
"""

from jaxbody.data.dataset import BodyDataset, load_dataset
from jaxbody.data.mesh_io import read_mesh, read_points, write_mesh
from jaxbody.data.spring import load_spring_folder
from jaxbody.data.synth import synthesize

__all__ = ["BodyDataset", "load_dataset", "read_mesh", "read_points", "write_mesh", "load_spring_folder",
           "synthesize"]
