"""Reading and writing POMDP model files (Cassandra's ``.pomdp`` format)."""

from apomdp.formats.pomdp_file import PomdpFile, parse_pomdp, read_pomdp, write_pomdp

__all__ = ["PomdpFile", "parse_pomdp", "read_pomdp", "write_pomdp"]
