// make_golden.js: reference embeddings for mcil's C++ Universal Sentence Encoder lite.
// runs the npm package's own pipeline (@energetic-ai/embeddings tokenizer + TensorFlow.js graph model,
// wasm backend, offline) on sentences.json and writes tests/lang_use/golden.json; also runs the
// reference tokenizer on a tiny committed vocab (tests/lang_use/tiny_vocab.json) so that tokenizer
// tests need no download.
//
//   cd lang/use/golden && npm ci && node make_golden.js [MODEL_DIR]   (default ../../../data/encoders/use-lite)
//
// also writes tests/lang_use/golden_tokens.json (reference ids for 400 seeded random strings).
// vectors are stored as int8 with one float scale per vector (x ~= scale * q). the quantization
// costs under 1e-5 in cosine (measured and written as quant_min_cos), far below the 1e-3 the test allows.
"use strict";
const fs = require("fs");
const path = require("path");
const core = require("@energetic-ai/core");
const { EmbeddingsModel } = require("@energetic-ai/embeddings");

const root = path.resolve(__dirname, "../../..");
const modelDir = path.resolve(process.argv[2] || path.join(root, "data/encoders/use-lite"));
const outPath = path.join(root, "tests/lang_use/golden.json");
const tinyVocabPath = path.join(root, "tests/lang_use/tiny_vocab.json");
const tinyOutPath = path.join(root, "tests/lang_use/tiny_vocab_expected.json");
const fuzzOutPath = path.join(root, "tests/lang_use/golden_tokens.json");

// random strings over an alphabet chosen to hit the tokenizer's corners: pieces with null scores
// (':'), combining marks, NFKC forms, spaces, digits, unknown scripts, emoji. seeded: reproducible.
function fuzzStrings(n) {
  const alphabet = [..."abcdeilnorstuyABCDEOT  .,:;:()/-'\"!?0123456789éèüñçÅ", "\u0301", "\u0308", "\u00a0", "ﬁ",
    "Ａ", "²", "①", "…", "“", "”", "—", "·", "5", "\t", "打", "я", "😀", "👍", "\ufffd", "::", "://", ":)", "http://",
    "the", "▁", "ing", "drawer", "open"];
  let x = 12345;
  const rnd = () => { x = (x * 1103515245 + 12345) % 2147483648; return x / 2147483648; };
  const out = [];
  for (let i = 0; i < n; i++) {
    const len = 1 + Math.floor(rnd() * 24);
    let s = "";
    for (let k = 0; k < len; k++) s += alphabet[Math.floor(rnd() * alphabet.length)];
    out.push(s);
  }
  return out;
}

// odd tokenizer inputs, run against the tiny vocab.
const tinyInputs = ["", " ", "  ", "open the drawer", "open  the drawer ", "opendrawer", "the café", "cafe\u0301",
  "ﬁ", "ＡＢ", "ab ab", "xyz", "q", "qq qq", "😀", "a😀😀b", "éé", "12 10", "x²", "ö", "Ö", "\t", "open\u00a0the",
  "ｏｐｅｎ", "打开", "ab".repeat(200)];

function quantize(v) {
  let m = 0;
  for (const x of v) m = Math.max(m, Math.abs(x));
  const scale = m > 0 ? m / 127 : 1;
  const q = new Int8Array(v.length);
  let dot = 0, nq = 0, nv = 0;
  for (let i = 0; i < v.length; i++) {
    q[i] = Math.max(-127, Math.min(127, Math.round(v[i] / scale)));
    const d = q[i] * scale;
    dot += d * v[i]; nq += d * d; nv += v[i] * v[i];
  }
  return { scale, b64: Buffer.from(q.buffer).toString("base64"), cos: dot / Math.sqrt(nq * nv) };
}

async function main() {
  await core.ready();
  const vocabulary = JSON.parse(fs.readFileSync(path.join(modelDir, "vocab.json"), "utf-8"));
  const model = await core.loadGraphModel(`file://${path.join(modelDir, "model.json")}`);
  const em = new EmbeddingsModel({ model, vocabulary });
  const sentences = JSON.parse(fs.readFileSync(path.join(__dirname, "sentences.json"), "utf-8")).sentences;
  const items = [];
  let quantMin = 1;
  for (const text of sentences) {
    const ids = em.tokenizer.encode(text);
    const v = await em.embed(text);  // batch of one, as mcil encodes
    const q = quantize(v);
    quantMin = Math.min(quantMin, q.cos);
    items.push({ text, ids, scale: q.scale, q: q.b64 });
  }
  const fuzz = fuzzStrings(400).map((text) => ({ text, ids: em.tokenizer.encode(text) }));
  fs.writeFileSync(fuzzOutPath, JSON.stringify({ format: "mcil-use-golden-tokens", version: 1, cases: fuzz }) + "\n");
  console.log(`wrote ${fuzz.length} tokenizer cases to ${fuzzOutPath}`);
  const pkg = JSON.parse(fs.readFileSync(path.join(modelDir, "package.json"), "utf-8"));
  const out = {
    format: "mcil-use-golden", version: 1,
    model: `${pkg.name}@${pkg.version}`,
    reference: `@energetic-ai/embeddings@0.2.0 + @energetic-ai/core@0.2.0 (tfjs-core ${core.version_core || "?"}, backend ${core.getBackend()})`,
    dim: 512, encoding: "int8 base64, x = scale * q", quant_min_cos: quantMin, items,
  };
  fs.writeFileSync(outPath, JSON.stringify(out) + "\n");
  console.log(`wrote ${items.length} vectors to ${outPath} (quant_min_cos ${quantMin.toFixed(7)})`);

  const tiny = JSON.parse(fs.readFileSync(tinyVocabPath, "utf-8"));
  const tm = new EmbeddingsModel({ model: null, vocabulary: tiny });
  const cases = tinyInputs.map((text) => ({ text, ids: tm.tokenizer.encode(text) }));
  fs.writeFileSync(tinyOutPath, JSON.stringify({ format: "mcil-use-tiny-tokens", version: 1, cases }, null, 0) + "\n");
  console.log(`wrote ${cases.length} tokenizer cases to ${tinyOutPath}`);
}
main().catch((e) => { console.error(e); process.exit(1); });
