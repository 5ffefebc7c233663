// Print the official JSON schema of a Foxglove message (default foxglove.SceneUpdate),
// as shipped by the @foxglove/schemas package, for the MCAP checks.
'use strict';
const schemas = require('@foxglove/schemas/jsonschema');
const name = (process.argv[2] || 'foxglove.SceneUpdate').replace(/^foxglove\./, '');
if (!schemas[name]) {
  console.error(`@foxglove/schemas has no schema ${name}`);
  process.exit(2);
}
process.stdout.write(JSON.stringify(schemas[name]));
