// Decode rpoemu's CDR payloads with Foxglove's own IDL parser and CDR reader, as the
// Foxglove app does for a channel of message encoding "cdr" and schema encoding "omgidl".
// stdin: [{name, idl, data (base64)}]; stdout: the messages, int64 as decimal strings.
const { parseIDL } = require("@foxglove/omgidl-parser");
const { MessageReader } = require("@foxglove/omgidl-serialization");

const plain = (v) =>
  typeof v === "bigint" ? v.toString()
    : ArrayBuffer.isView(v) ? Array.from(v)
      : Array.isArray(v) ? v.map(plain)
        : v && typeof v === "object"
          ? Object.fromEntries(Object.entries(v).map(([k, x]) => [k, plain(x)]))
          : v;

const cases = JSON.parse(require("fs").readFileSync(0, "utf8"));
const out = cases.map((c) =>
  plain(new MessageReader(c.name, parseIDL(c.idl)).readMessage(Buffer.from(c.data, "base64"))));
process.stdout.write(JSON.stringify(out));
