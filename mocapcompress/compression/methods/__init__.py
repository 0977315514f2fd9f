"""compression/methods"""
