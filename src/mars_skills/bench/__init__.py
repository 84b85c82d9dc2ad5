"""Benchmark commands (`mars bench ...`): they measure and print JSON; they are not tests."""
