// Compiles every JSON Schema given (files, or one JSON array of schemas on stdin) with ajv in strict mode
// (every strict option an error, not a log) and prints one JSON line: {"<name>": "<error>" | null}.
//   node ajv_strict.js FILE...      or      node ajv_strict.js - < schemas.json
// ajv is looked up from NODE_PATH (tests/test_wire.py installs it with npm into a cache folder).
const fs = require("fs");
const Ajv = require("ajv");

const named = {};
if (process.argv[2] === "-") {
  const docs = JSON.parse(fs.readFileSync(0, "utf8"));
  for (const [name, schema] of Object.entries(docs)) named[name] = schema;
} else {
  for (const file of process.argv.slice(2)) named[file] = JSON.parse(fs.readFileSync(file, "utf8"));
}
const out = {};
for (const [name, schema] of Object.entries(named)) {
  const ajv = new Ajv({ strict: true, allErrors: true });
  try {
    ajv.compile(schema);
    out[name] = null;
  } catch (e) {
    out[name] = String(e.message || e);
  }
}
console.log(JSON.stringify(out));
