"""model/reference"""
