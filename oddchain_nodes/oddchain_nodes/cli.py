"""placeholder, replaced below"""
def main():
    print("hi")
