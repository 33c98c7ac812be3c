"""The base layer every package of the project may import: files, config loader, progress, command plumbing.

It imports no other package of the project (tests/test_architecture.py checks).
"""
