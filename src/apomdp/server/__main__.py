"""``python -m apomdp.server [--host H] [--port P] [--db F] [--token T]``: ``apomdp serve``."""

import sys

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # before numpy loads (see apomdp.cli.blas)

from apomdp.cli.server_cmds import serve_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(serve_main(sys.argv[1:]))
