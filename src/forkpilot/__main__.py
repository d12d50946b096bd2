from forkpilot.cli import main

main()
