#!/usr/bin/env python3
"""Validates JSON documents against a JSON Schema (draft 7) with python3-jsonschema.

usage: validate_json.py SCHEMA[#NAME] FILE...   (FILE '-' is stdin; a file holds one JSON
document, or one JSON object per line). SCHEMA#NAME validates against the schema's
definitions/NAME (e.g. schema/attractor-cli.v1.schema.json#fit). References between the schemas
of SCHEMA's folder resolve to those files (by their $id), never to the network. Exit 0 when every
document is valid, 1 (one line per error naming the file, the document's line and the path inside
it) otherwise, 2 for unreadable input or an unknown NAME.
"""
import glob
import json
import os
import sys

import jsonschema


def documents(name):
    text = sys.stdin.read() if name == "-" else open(name, encoding="utf-8").read()
    try:
        yield 1, json.loads(text)
        return
    except json.JSONDecodeError:
        pass
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip():
            yield number, json.loads(line)


def main(argv):
    if len(argv) < 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    path, _, name = argv[1].partition("#")
    store = {}
    for other in glob.glob(os.path.join(os.path.dirname(os.path.abspath(path)), "*.schema.json")):
        with open(other, encoding="utf-8") as f:
            document = json.load(f)
        jsonschema.Draft7Validator.check_schema(document)
        store[document.get("$id", "file://" + other)] = document
    with open(path, encoding="utf-8") as f:
        schema = json.load(f)
    jsonschema.Draft7Validator.check_schema(schema)
    base = schema.get("$id", "file://" + os.path.abspath(path))
    store[base] = schema
    resolver = jsonschema.RefResolver(base_uri=base, referrer=schema, store=store)
    target = schema
    if name:
        if name not in schema.get("definitions", {}):
            print(f"{path}: no definition {name!r} (it has {', '.join(sorted(schema.get('definitions', {})))})",
                  file=sys.stderr)
            return 2
        target = {"$ref": base + "#/definitions/" + name}
    validator = jsonschema.Draft7Validator(target, resolver=resolver)
    failed = 0
    for name in argv[2:]:
        try:
            for line, doc in documents(name):
                for error in validator.iter_errors(doc):
                    path = "/".join(str(p) for p in error.absolute_path) or "(root)"
                    print(f"{name}:{line}: {path}: {error.message}")
                    failed += 1
        except (OSError, json.JSONDecodeError) as e:
            print(f"{name}: {e}", file=sys.stderr)
            return 2
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
