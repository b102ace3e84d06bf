"""Clicks and slider moves injected into a Meshcat page from Python (no browser), for the live tests."""

import msgpack


def click(meshcat, name):
    meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": name}))


def slide(meshcat, name, value):
    meshcat._InjectWebsocketMessage(msgpack.packb({"type": "slider", "name": name, "value": float(value)}))
