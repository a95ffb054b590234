"""Every command line of wingflap, and only command lines.

One module per command, each with ``main(argv) -> exit status``: ``main`` (the
``wingflap`` dispatcher, ``--version``), ``run``, ``flutter``, ``report``, ``build``,
``check``, ``ssp`` (``export-ssp``), ``linearize``. argparse is used nowhere else in the
package. Exit status is the same for every command: 0 done, 1 a run or check failed, 2
a usage error, 130/143 interrupted. The top layer: may import anything in wingflap;
nothing imports it (``wingflap.__main__`` aside). See docs/architecture.md.
"""
