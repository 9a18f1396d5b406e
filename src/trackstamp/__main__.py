from trackstamp.cli import run

run()
