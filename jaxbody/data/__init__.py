"""Data, the pipeline's first stage: body populations and the files they live in.

A :class:`BodyDataset` is N registered bodies on one topology (metres, Z up,
feet on the floor). It comes from Anny (:mod:`.synth`, the default
population), from a SPRING download (:mod:`.spring`), or from a dataset file;
meshes are read and written by :mod:`.mesh_io`, jaxbody's own files by the one
checksummed container of :mod:`.container`, and :mod:`.mesh_graph` answers the
topology questions (edges, parts, normals, floor placement) every later stage asks.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "BodyDataset": ".dataset",
    "load_dataset": ".dataset",
    "load_mesh": ".mesh_io",
    "read_points": ".mesh_io",
    "save_mesh": ".mesh_io",
    "load_spring_folder": ".spring",
    "synthesize": ".synth",
})
