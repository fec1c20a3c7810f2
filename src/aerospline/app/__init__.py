"""Application layer: long-running jobs built on the mission layer and the file formats.

Campaign jobs and their executors, and the programs of the flying system, live here; ``cli``
only parses arguments and prints what these return.
"""
