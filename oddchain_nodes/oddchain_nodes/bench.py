def main(args):
    raise SystemExit("bench: todo")
