const fs = require('fs');
const validator = require('gltf-validator');
const path = process.argv[2];
const data = new Uint8Array(fs.readFileSync(path));
validator.validateBytes(data, { maxIssues: 100 }).then((report) => {
  const s = report.issues;
  console.log(JSON.stringify({ file: path, errors: s.numErrors, warnings: s.numWarnings, infos: s.numInfos, hints: s.numHints, messages: s.messages.filter(m => m.severity <= 1).slice(0, 20) }));
  process.exit(s.numErrors + s.numWarnings > 0 ? 1 : 0);
}).catch((e) => { console.error(e); process.exit(2); });
