// Reads a fondue MCAP log with Foxglove's TypeScript reader (@mcap/core) and prints what it
// found as JSON: per-topic message counts (from the data, CRCs validated), the statistics
// record, metadata names and attachment names. Usage: node read_log.mjs LOG.mcap
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";

const path = process.argv[2];
const handle = await open(path, "r");
const readable = {
  size: async () => BigInt((await handle.stat()).size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await handle.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
const decompressHandlers = await loadDecompressHandlers();
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
const counts = {};
let last = -1n;
let ordered = true;
for await (const msg of reader.readMessages({ validateCrcs: true })) {
  const topic = reader.channelsById.get(msg.channelId).topic;
  counts[topic] = (counts[topic] ?? 0) + 1;
  if (msg.logTime < last) ordered = false;
  last = msg.logTime;
}
const schemas = {};
for (const ch of reader.channelsById.values()) {
  schemas[ch.topic] = { schema: reader.schemasById.get(ch.schemaId)?.name ?? "", encoding: ch.messageEncoding };
}
const metadata = [];
for await (const m of reader.readMetadata()) metadata.push(m.name);
const attachments = [];
for await (const a of reader.readAttachments({ validateCrcs: true })) attachments.push(a.name);
const stats = reader.statistics;
console.log(JSON.stringify({
  profile: reader.header.profile,
  counts,
  schemas,
  ordered,
  statistics: stats ? { messageCount: Number(stats.messageCount), chunkCount: stats.chunkCount } : null,
  chunks: reader.chunkIndexes.length,
  metadata,
  attachments,
}));
await handle.close();
