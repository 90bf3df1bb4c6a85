from demokit.cli import run

run()
