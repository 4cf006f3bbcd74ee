# expect: 4:37: include[1]: include file not found: '../labs/hall-z.yaml'
isoplan: 1
standard: ISO 18646-2:2024
include: [../robots/courier-x.yaml, ../labs/hall-z.yaml]
name: missing include
tests: {mapping: {}}
