"""``python -m apomdp.server [--host H] [--port P] [--db F] [--token T]``: ``apomdp serve``."""

import sys

from apomdp.cli.server_cmds import serve_main

if __name__ == "__main__":
    sys.exit(serve_main(sys.argv[1:]))
