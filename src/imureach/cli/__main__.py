from imureach.cli import run

run()
