"""The live view: the robot for Foxglove (transforms, membrane) and its WebSocket server.

Plain Python on the Foxglove SDK (foxglove-sdk from PyPI), no rclpy: nodes/foxglove_server
wires it to the graph, tools/flipper_bag uses the scene for a bag's exported copy.
"""
