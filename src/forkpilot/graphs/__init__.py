"""Graph files shipped with forkpilot (load one by bare name: ``load_graph("demo")``)."""
