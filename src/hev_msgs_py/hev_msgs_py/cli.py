"""``hev-contract``: print the topic contract as a markdown table (the README's table comes from it)."""
import argparse

from .topics import contract_table_markdown


def main(argv=None) -> int:
    # no options besides --help: an unexpected argument is a usage error (exit 2), not silently ignored
    argparse.ArgumentParser(prog='hev-contract', description=__doc__.split(':', 1)[1].strip()).parse_args(argv)
    print(contract_table_markdown())
    return 0
