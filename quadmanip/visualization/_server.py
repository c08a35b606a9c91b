"""``python -m quadmanip.visualization._server PARENT_PID HOST``: Meshcat's server (meshcat's
``zmqserver``) that ends with the process ``PARENT_PID`` whatever ends it
(:func:`quadmanip._lifeline.die_with_parent`), its web server listening on ``HOST`` only
(``127.0.0.1`` unless asked: meshcat 0.3.2 itself listens on every interface)."""

from __future__ import annotations

import sys


def main(argv: list[str]) -> None:
    from quadmanip._lifeline import die_with_parent

    parent_pid, host = int(argv[0]), argv[1]
    die_with_parent(parent_pid)
    import tornado.web
    from meshcat.servers import zmqserver

    listen = tornado.web.Application.listen

    def listen_on_host(self, port, address=None, **kwargs):
        return listen(self, port, address=host if address is None else address, **kwargs)

    tornado.web.Application.listen = listen_on_host
    sys.argv = ["meshcat-server"]
    zmqserver.main()


if __name__ == "__main__":
    main(sys.argv[1:])
